"""Hostile files and arguments (issue 12): each ends in one line naming the file, exit 2.

Every case here failed on the revision before it with a traceback, a MemoryError or a
silent acceptance. The CLI runs as a process, as a user runs it.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.files.strict_json import parse_json
from surveillance_synth.formats.files.strict_yaml import compose_yaml
from surveillance_synth.formats.files.writing import write_atomic
from surveillance_synth.formats.world_file import parse_world
from synth_testlib import PAPER5X5, run_cli

CLI = [sys.executable, "-m", "surveillance_synth"]
WORLD = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds" / "paper5x5.yaml"


def one_line_exit_2(proc: subprocess.CompletedProcess[str], *expected: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1, proc.stderr[-2000:]
    for text in expected:
        assert text in proc.stderr, proc.stderr


def world_text(**replace: str) -> str:
    text = WORLD.read_text()
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new, 1)
    return text


@pytest.fixture(scope="module")
def strategy_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("strategy") / "s.json"
    proc = run_cli("solve", PAPER5X5, "--spec", "G p5", "--strategy-out", out)
    assert proc.returncode == 0, proc.stderr
    return out


# -- YAML: empty values, constructed scalars, tags, aliases, duplicates, nesting ------------


PWNED = Path(os.environ.get("TMPDIR", "/tmp")) / f"surveillance-pwned-{os.getpid()}"


def _world_cases() -> dict[str, tuple[str, str]]:
    base = WORLD.read_text()
    fmt = base.index("format:")
    lol = "".join(f"l{i}: &l{i} [{','.join([f'*l{i - 1}'] * 9)}]\n" for i in range(1, 10))
    return {
        "empty name": ("format: surveillance-world/1\nname:\nmap: |\n  AT\n", "name"),
        "empty spec": (base + "spec:\n", "spec"),
        "empty speed": (world_text(**{"speed: 1": "speed: "}), "speed"),
        "cut after format": (base[: fmt + len("format: ")], "format"),
        "timestamp name": (world_text(**{"name: paper-5x5": "name: 2001-02-30"}), "YAML"),
        "int tag": (world_text(**{"speed: 1": "speed: !!int abc"}), "YAML"),
        "python name": (world_text(**{"name: paper-5x5": "name: !!python/name:os.system"}), "tag"),
        "python apply": (
            world_text(
                **{"name: paper-5x5": f"name: !!python/object/apply:os.system [touch {PWNED}]"}
            ),
            "tag",
        ),
        "alias bomb in name": ('l0: &l0 "lol"\n' + lol + "name: *l9\n", "alias"),
        "alias bomb in spec": (
            world_text(**{"format:": 'x: &x "G p1"\nformat:'}) + "spec: *x\n",
            "alias",
        ),
        "duplicate key": (base + "spec: G p5\nspec: G p2\n", "duplicate key 'spec'"),
        "nested 100000": ("format: surveillance-world/1\nname: " + "[" * 100_000, "nested"),
        "nested mappings": ("a:\n" + "".join(" " * i + "b:\n" for i in range(1, 200)), "nested"),
        "500x500": (
            "format: surveillance-world/1\nmap: |\n" + ("  " + "." * 500 + "\n") * 500,
            "at most",
        ),
        "1x200000": (
            "format: surveillance-world/1\nmap: |\n  A" + "." * 200_000 + "T\n",
            "at most",
        ),
        "utf-16": ("\ufeff" + base, "not UTF-8"),
    }


WORLD_CASES = _world_cases()


@pytest.mark.parametrize("case", list(WORLD_CASES))
def test_hostile_world_files_are_refused_in_one_line(case: str, tmp_path: Path) -> None:
    text, expected = WORLD_CASES[case]
    path = tmp_path / "w.yaml"
    path.write_bytes(text.encode("utf-16") if case == "utf-16" else text.encode())
    started = time.perf_counter()
    proc = run_cli("solve", path, "--spec", "G p5")
    one_line_exit_2(proc, str(path), expected)
    assert not PWNED.exists()
    # refused, not worked through: the bound is generous (process start-up included)
    assert time.perf_counter() - started < 60


def test_an_empty_range_is_null_as_yaml_says(tmp_path: Path) -> None:
    path = tmp_path / "w.yaml"
    path.write_text(world_text(**{"range: null": "range: "}))
    proc = run_cli("solve", path, "--spec", "G p5")
    assert proc.returncode == 0, proc.stderr
    assert "G p5: realizable" in proc.stdout


def test_duplicate_keys_name_line_and_column() -> None:
    with pytest.raises(InputError, match=r"w\.yaml:3:1: malformed YAML: duplicate key 'b'"):
        compose_yaml("b: 1\nc: 2\nb: 3\n", "w.yaml")


def test_an_anchor_without_an_alias_is_fine() -> None:
    node = compose_yaml("a: &x 1\nb: [&y 2, 3]\n", "w.yaml")
    assert yaml.SafeLoader("").construct_document(node) == {"a": 1, "b": [2, 3]}
    world = parse_world(world_text(**{"name: paper-5x5": "name: &n paper-5x5"}), "w.yaml")
    assert world.to_game().to_json() == json.loads(PAPER5X5.read_text())  # the name too


# -- JSON: bytes, nesting, huge integers, sizes --------------------------------------------


def _game_cases() -> dict[str, tuple[bytes, str]]:
    good = PAPER5X5.read_bytes()
    text = good.decode().replace('"initial":15', '"initial":' + "9" * 5000)
    n = 200_000
    huge = {
        "format": "surveillance-game/1",
        "agent": {"initial": 0, "moves": [[0]]},
        "target": {"initial": 0, "moves": [[0]] * n},
        "visible": [[]],
    }
    return {
        "byte 0xff": (good[:100] + b"\xff" + good[100:], "not UTF-8"),
        "utf-16 bom": (good.decode().encode("utf-16"), "not UTF-8"),
        "binary": (bytes(range(256)) * 64, "not UTF-8"),
        "nested 100000": (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
        "nested objects": (b'{"a":' * 100_000 + b"1" + b"}" * 100_000, "nested too deeply"),
        "5000-digit initial": (text.encode(), "5000 digits"),
        "NaN": (good.replace(b'"initial":15', b'"initial":NaN'), "NaN"),
        "200000 target locations": (json.dumps(huge).encode(), "at most"),
    }


GAME_CASES = _game_cases()


@pytest.mark.parametrize("case", list(GAME_CASES))
def test_hostile_game_files_are_refused_in_one_line(case: str, tmp_path: Path) -> None:
    content, expected = GAME_CASES[case]
    path = tmp_path / "g.json"
    path.write_bytes(content)
    proc = run_cli("solve", path, "--spec", "G p5")
    one_line_exit_2(proc, str(path), expected)


def test_a_bigger_bound_can_be_asked_for(tmp_path: Path) -> None:
    n = 50_000
    game = {
        "format": "surveillance-game/1",
        "agent": {"initial": 0, "moves": [[0]]},
        "target": {"initial": 0, "moves": [[0]] * n},
        "visible": [[]],
    }
    path = tmp_path / "g.json"
    path.write_text(json.dumps(game))
    one_line_exit_2(run_cli("solve", path, "--spec", "G p1"), "50000 locations, at most 40000")
    proc = run_cli("--max-locations", "60000", "solve", path, "--spec", "G p1")
    assert proc.returncode == 0, proc.stderr
    assert "G p1: realizable" in proc.stdout


PARTITION = b"[[0,1,2,3,4,5,6,7,8,9],[10,11,12,13,14,15,16,17,18,19,20,21]]"
FILE_MUTATIONS = {
    "partition": [
        (PARTITION[:20] + b"\xff" + PARTITION[20:], "not UTF-8"),
        (b"[" * 100_000, "nested too deeply"),
        (PARTITION.replace(b"[0,", b"[" + b"7" * 5000 + b",", 1), "5000 digits"),
    ],
    "strategy": [
        (lambda t: t[:50] + b"\xff" + t[50:], "not UTF-8"),
        (lambda t: b'{"a":' * 100_000, "nested too deeply"),
        (lambda t: t.replace(b'"initial":4', b'"initial":' + b"4" * 5000, 1), "5000 digits"),
        (
            lambda t: t.encode("utf-16") if isinstance(t, str) else t.decode().encode("utf-16"),
            "not UTF-8",
        ),
    ],
}


@pytest.mark.parametrize("k", range(3))
def test_hostile_partition_files(k: int, tmp_path: Path) -> None:
    content, expected = FILE_MUTATIONS["partition"][k]
    path = tmp_path / "p.json"
    path.write_bytes(content)
    proc = run_cli("solve", PAPER5X5, "--spec", "G p5", "--partition", path)
    one_line_exit_2(proc, str(path), expected)


@pytest.mark.parametrize("k", range(4))
def test_hostile_strategy_files(k: int, strategy_file: Path, tmp_path: Path) -> None:
    mutate, expected = FILE_MUTATIONS["strategy"][k]
    path = tmp_path / "s.json"
    content = mutate(strategy_file.read_bytes())
    assert content != strategy_file.read_bytes()
    path.write_bytes(content)
    proc = run_cli("verify", PAPER5X5, path, "--spec", "G p5")
    one_line_exit_2(proc, str(path), expected)


@pytest.mark.parametrize(
    "spec", ["G p" + "9" * 5000, "GF p_" + "1" * 20, "G p5 & " * 5000 + "G p5"]
)
def test_huge_numbers_and_lengths_in_a_spec(spec: str) -> None:
    proc = run_cli("solve", PAPER5X5, "--spec", spec)
    one_line_exit_2(proc, "spec:", "at most")


def test_a_file_larger_than_the_bound(tmp_path: Path) -> None:
    path = tmp_path / "g.json"
    path.write_bytes(b" " * (3 * 2**20))
    env = {**os.environ, "SURVEILLANCE_MAX_FILE_MB": "2"}
    proc = subprocess.run(
        [*CLI, "solve", str(path), "--spec", "G p5"],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    one_line_exit_2(proc, str(path), "larger than 2 MB")


def test_parse_json_refuses_nan_long_integers_and_duplicate_keys() -> None:
    with pytest.raises(InputError, match="x: Infinity is not a JSON number"):
        parse_json("[Infinity]", "x")
    with pytest.raises(InputError, match="x: an integer of 5000 digits, at most 4300"):
        parse_json("[" + "7" * 5000 + "]", "x")
    with pytest.raises(InputError, match="x: duplicate key 'initial' in an object"):
        parse_json('{"initial": 4, "initial": 999}', "x")
    assert parse_json("[-123456789012345678901]", "x") == [-123456789012345678901]


# -- writing: atomic, and saying what was not written ------------------------------------


def test_write_atomic_keeps_the_old_file_when_the_write_fails(tmp_path: Path) -> None:
    path = tmp_path / "out.json"
    path.write_text("old")
    with pytest.raises(TypeError):
        write_atomic(path, 12)  # type: ignore[arg-type]
    assert path.read_text() == "old"
    assert os.listdir(tmp_path) == ["out.json"]
    write_atomic(path, "new")
    assert path.read_text() == "new"
    assert os.listdir(tmp_path) == ["out.json"]


def _limit_file_size() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (512, 512))


def test_a_full_disk_keeps_the_old_strategy(tmp_path: Path) -> None:
    """A file size limit stands in for a full disk: the write fails with EFBIG."""
    out = tmp_path / "strategy.json"
    out.write_text("the old strategy")
    proc = subprocess.run(
        [*CLI, "solve", str(PAPER5X5), "--spec", "G p5", "--strategy-out", str(out)],
        capture_output=True,
        text=True,
        preexec_fn=_limit_file_size,
        check=False,
    )
    one_line_exit_2(proc, str(out), "cannot write strategy")
    assert out.read_text() == "the old strategy"
    assert os.listdir(tmp_path) == ["strategy.json"]


def test_unrealizable_with_strategy_out_says_nothing_was_written(tmp_path: Path) -> None:
    out = tmp_path / "strategy.json"
    proc = run_cli("solve", PAPER5X5, "--spec", "G p2", "--strategy-out", out)
    assert proc.returncode == 0, proc.stderr
    assert "unrealizable" in proc.stdout
    assert f"no strategy written to {out}" in proc.stderr
    assert not out.exists()


def test_sigint_ends_solve_in_one_line_with_130(tmp_path: Path) -> None:
    out = tmp_path / "strategy.json"
    world = tmp_path / "open.yaml"
    world.write_text(
        "format: surveillance-world/1\nmap: |\n"
        + "".join(
            "  "
            + ("A" if r == 0 else "")
            + "." * (40 - (r == 0) - (r == 39))
            + ("T" if r == 39 else "")
            + "\n"
            for r in range(40)
        )
        + "agent: {speed: 2, may_stay: true}\ntarget: {speed: 1, may_stay: true}\n"
        + "sensor: {range: 4}\n"
    )
    proc = subprocess.Popen(
        [*CLI, "-v", "solve", str(world), "--spec", "GF p1", "--strategy-out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a test run started in the background by a shell without job control ignores
        # SIGINT, and a child inherits that (Python then installs no handler): the solve
        # gets the default disposition, as a user's terminal gives it
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # noqa: PLW1509 (no threads here)
    )
    assert proc.stderr is not None
    line = proc.stderr.readline()
    while line and "antichains: solving" not in line:  # wait until the solve is under way
        line = proc.stderr.readline()
    assert "antichains: solving" in line, line
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr[-2000:]
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1] == "surveillance_synth: interrupted"
    assert not out.exists() and os.listdir(tmp_path) == ["open.yaml"]


# -- counterexamples: one reader, checked by verify --------------------------------------


@pytest.fixture(scope="module")
def counterexample_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cex") / "answer.json"
    proc = run_cli("solve", PAPER5X5, "--spec", "G p2", "--json")
    assert proc.returncode == 0, proc.stderr
    out.write_text(proc.stdout)
    assert json.loads(proc.stdout)["realizable"] is False
    return out


def test_verify_checks_a_counterexample(counterexample_file: Path, tmp_path: Path) -> None:
    proc = run_cli("verify", PAPER5X5, counterexample_file, "--spec", "G p2")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.startswith("OK: counterexample is a target win")
    # the same counterexample does not refute a spec it does not break
    proc = run_cli("verify", PAPER5X5, counterexample_file, "--spec", "G p20")
    assert proc.returncode == 1 and proc.stdout.startswith("FAILED (leaf)"), proc.stdout
    # a belief with a cell the true one lacks is caught (a part of the true one is a
    # commitment of the target's, checked on: verify_counterexample)
    data = json.loads(counterexample_file.read_text())
    nodes = data["counterexample"]["nodes"]
    cells = sorted({c for n in nodes for c in n["belief"]})
    node = next(n for n in nodes[1:] if 1 < len(n["belief"]) < len(cells))
    node["belief"] = sorted({*node["belief"], next(c for c in cells if c not in node["belief"])})
    forged = tmp_path / "forged.json"
    forged.write_text(json.dumps(data["counterexample"]))
    proc = run_cli("verify", PAPER5X5, forged, "--spec", "G p2")
    assert proc.returncode == 1 and proc.stdout.startswith("FAILED (belief)"), proc.stdout


def _cex_mutations() -> dict[str, tuple[Any, str]]:
    return {
        "nodes a string": (lambda c: {**c, "nodes": "x"}, "counterexample.nodes"),
        "no nodes": (lambda c: {**c, "nodes": []}, "counterexample.nodes"),
        "initial out of range": (lambda c: {**c, "initial": 10**6}, "counterexample.initial"),
        "agent missing": (lambda c: _node(c, 0, agent=None), "nodes[0].agent"),
        "agent a float": (lambda c: _node(c, 0, agent=4.0), "nodes[0].agent"),
        "belief empty": (lambda c: _node(c, 0, belief=[]), "nodes[0].belief"),
        "belief out of range": (lambda c: _node(c, 0, belief=[99]), "nodes[0].belief[0]"),
        "observation odd": (lambda c: _node(c, 0, observation="seen:x"), "nodes[0].observation"),
        "next not an object": (lambda c: _node(c, 0, next=[1]), "nodes[0].next"),
        "next key": (lambda c: _node(c, 0, next={"north": 1}), "nodes[0].next"),
        "next target": (lambda c: _node(c, 0, next={"3": 10**6}), "nodes[0].next['3']"),
        "violates a string": (lambda c: _node(c, 0, violates="yes"), "nodes[0].violates"),
    }


def _node(cex: dict[str, Any], d: int, **fields: Any) -> dict[str, Any]:
    nodes = [dict(n) for n in cex["nodes"]]
    for key, value in fields.items():
        if value is None:
            nodes[d].pop(key, None)
        else:
            nodes[d][key] = value
    return {**cex, "nodes": nodes}


CEX_MUTATIONS = _cex_mutations()


@pytest.mark.parametrize("case", list(CEX_MUTATIONS))
def test_malformed_counterexamples_name_the_field(
    case: str, counterexample_file: Path, tmp_path: Path
) -> None:
    mutate, expected = CEX_MUTATIONS[case]
    cex = json.loads(counterexample_file.read_text())["counterexample"]
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"counterexample": mutate(cex)}))
    proc = run_cli("verify", PAPER5X5, path, "--spec", "G p2")
    one_line_exit_2(proc, str(path), expected)


def test_the_counterexample_model_round_trips(counterexample_file: Path) -> None:
    from surveillance_synth.model.game import load_game
    from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample

    game = load_game(PAPER5X5)
    data = json.loads(counterexample_file.read_text())["counterexample"]
    cex = ConcreteCounterexample.from_json(data, game)
    assert cex.to_json() == data
    assert ConcreteCounterexample.from_json(cex.to_json(), game) == cex
    assert cex.depth() is not None and cex.depth() >= 1


# -- a red-team pass over this module's first version (issue 12, "go looking") -----------


def _world_with(line: str) -> str:
    return f"format: surveillance-world/1\nmap: |\n  A.T\n{line}\n"


RED_TEAM_WORLDS = {
    "bool tag": (_world_with("agent: {speed: 1, may_stay: !!bool x}"), "plain YAML value"),
    "empty int tag": (_world_with('agent: {speed: !!int ""}'), "plain YAML value"),
    "sign int tag": (_world_with("agent: {speed: !!int -}"), "plain YAML value"),
    "empty float tag": (_world_with('sensor: {range: !!float ""}'), "plain YAML value"),
    "bad timestamp": (_world_with("name: !!timestamp x"), "plain YAML value"),
    "tag on format": ("format: !!bool x\n", "plain YAML value"),
    "bell in a name": (_world_with("name: t\x07"), "#x0007"),
    "NUL byte": (_world_with("name: t\x00"), "#x0000"),
    "huge description list": (
        _world_with("description: [" + ", ".join(["1"] * 30_000) + "]"),
        "more than 20000 YAML nodes",
    ),
    "open 100x100, unlimited range": (
        "format: surveillance-world/1\nmap: |\n"
        + "".join(
            "  " + ("A" if r == 0 else ".") + "." * 98 + ("T" if r == 99 else ".") + "\n"
            for r in range(100)
        ),
        "give a smaller sensor.range",
    ),
    "newline in a partition name": (_world_with('partitions: {"a\\nb": x}'), "partitions.a\\nb"),
}


@pytest.mark.parametrize("case", list(RED_TEAM_WORLDS))
def test_red_team_worlds(case: str, tmp_path: Path) -> None:
    text, expected = RED_TEAM_WORLDS[case]
    path = tmp_path / "w.yaml"
    path.write_text(text)
    one_line_exit_2(run_cli("export", path), str(path), expected)


@pytest.mark.parametrize("reach", [".inf", "1.0e+200", "9" * 500])
def test_a_range_beyond_the_map_is_unlimited(reach: str, tmp_path: Path) -> None:
    path = tmp_path / "w.yaml"
    path.write_text(_world_with(f"sensor: {{range: {reach}}}"))
    unlimited = tmp_path / "u.yaml"
    unlimited.write_text(_world_with("sensor: {range: null}"))
    proc = run_cli("export", path)
    assert proc.returncode == 0, proc.stderr
    assert (
        json.loads(proc.stdout)["visible"]
        == json.loads(run_cli("export", unlimited).stdout)["visible"]
    )


@pytest.mark.parametrize("verb", ["solve", "verify", "partition", "export"])
def test_a_fifo_is_refused_not_waited_on(verb: str, tmp_path: Path) -> None:
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    args = {
        "solve": ["solve", fifo, "--spec", "G p5"],
        "verify": ["verify", PAPER5X5, fifo, "--spec", "G p5"],
        "partition": ["solve", PAPER5X5, "--spec", "G p5", "--partition", fifo],
        "export": ["export", fifo],
    }[verb]
    one_line_exit_2(run_cli(*args, timeout=60), str(fifo), "not a regular file")


@pytest.mark.parametrize("value", ["inf", "1e400", "1e30", "nan", "-1"])
def test_bounds_given_on_the_command_line_are_checked(value: str) -> None:
    one_line_exit_2(
        run_cli("--max-file-mb", value, "solve", PAPER5X5, "--spec", "G p5"), "--max-file-mb"
    )


@pytest.mark.parametrize("value", ["inf", "1e400", "-3", "x"])
def test_bounds_in_the_environment_fall_back_to_the_default(value: str) -> None:
    proc = subprocess.run(
        [*CLI, "solve", str(PAPER5X5), "--spec", "G p5"],
        capture_output=True,
        text=True,
        env={**os.environ, "SURVEILLANCE_MAX_FILE_MB": value, "SURVEILLANCE_MAX_LOCATIONS": value},
        check=False,
    )
    assert proc.returncode == 0, proc.stderr


def test_paths_and_names_with_line_breaks_stay_on_one_line(tmp_path: Path) -> None:
    one_line_exit_2(run_cli("solve", tmp_path / "no\nexist.json", "--spec", "G p5"), "no\\nexist")
    game = json.loads(PAPER5X5.read_text())
    game["target"]["labels"] = {"a\nb\u2028c": [0]}
    path = write_json(tmp_path / "g.json", game)
    one_line_exit_2(run_cli("solve", path, "--spec", "G p5"), "a\\nb\\u2028c")


def write_json(path: Path, data: object) -> Path:
    path.write_text(json.dumps(data))
    return path


def test_no_verb_is_one_line() -> None:
    proc = subprocess.run(CLI, capture_output=True, text=True, check=False)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "verb" in proc.stderr


def test_duplicate_json_keys_are_refused(tmp_path: Path) -> None:
    text = PAPER5X5.read_text().replace('"initial":15', '"initial":15,"initial":3', 1)
    path = tmp_path / "g.json"
    path.write_text(text)
    one_line_exit_2(run_cli("solve", path, "--spec", "G p5"), "duplicate key 'initial'")


def test_outputs_that_cannot_be_files_are_refused_before_the_work(tmp_path: Path) -> None:
    dangling = tmp_path / "link"
    dangling.symlink_to(tmp_path / "nowhere" / "x.json")
    cases = {
        tmp_path: "folder",
        tmp_path / "a-file" / "s.json": "not a folder",
        dangling: "symbolic link to nothing",
        Path("/dev/null"): "not a regular file",
    }
    (tmp_path / "a-file").write_text("")
    for out, expected in cases.items():
        proc = run_cli("solve", PAPER5X5, "--spec", "G p5", "--strategy-out", out)
        one_line_exit_2(proc, "--strategy-out", expected)
    # a missing folder on the way is made
    deep = tmp_path / "missing" / "deeper" / "s.json"
    assert run_cli("solve", PAPER5X5, "--spec", "G p5", "--strategy-out", deep).returncode == 0
    assert json.loads(deep.read_text())["format"] == "surveillance-strategy/1"
    assert Path("/dev/null").is_char_device()
    # a link to a file: the file is written, the link stays a link
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "to-real"
    link.symlink_to(real)
    assert run_cli("solve", PAPER5X5, "--spec", "G p5", "--strategy-out", link).returncode == 0
    assert link.is_symlink() and json.loads(real.read_text())["format"] == "surveillance-strategy/1"


def test_a_bad_spec_is_refused_before_the_world_is_built(tmp_path: Path) -> None:
    path = tmp_path / "w.yaml"
    path.write_text(RED_TEAM_WORLDS["open 100x100, unlimited range"][0])
    one_line_exit_2(run_cli("solve", path, "--spec", "G G"), "spec:")


def test_standard_output_that_fails_is_one_line() -> None:
    with Path("/dev/full").open("w") as full:
        proc = subprocess.run(
            [*CLI, "verify", str(PAPER5X5), str(PAPER5X5), "--spec", "G p5"],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            check=False,
        )
    # the game file is no strategy: the verdict never gets printed, one line instead
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    with Path("/dev/full").open("w") as full:
        proc = subprocess.run(
            [*CLI, "solve", str(PAPER5X5), "--spec", "G p5", "--json"],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            check=False,
        )
    assert proc.returncode == 2 and "standard output: No space left" in proc.stderr
    assert proc.stderr.count("\n") == 1
    pipe = subprocess.Popen(
        [*CLI, "solve", str(PAPER5X5), "--spec", "G p5", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert pipe.stdout is not None and pipe.stderr is not None
    pipe.stdout.close()  # the reader goes away before the answer is printed
    err = pipe.stderr.read().decode()
    assert pipe.wait(60) == 141 and "Traceback" not in err
    closed = subprocess.run(
        [*CLI, "export", str(WORLD)],
        stdout=None,
        stderr=subprocess.PIPE,
        text=True,
        check=False,
        preexec_fn=lambda: os.close(1),
    )
    assert closed.returncode == 2 and "standard output is closed" in closed.stderr
