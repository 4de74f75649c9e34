"""The command line (CONTRACT §5): answers, files, and one-line errors with exit 2."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from synth_testlib import PAPER5X5, run_cli

WORLDS = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds"


def reference() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(PAPER5X5.read_text())
    return data


def write(tmp_path: Path, name: str, data: Any) -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


@pytest.mark.parametrize(("spec", "realizable"), [("G p5", True), ("G p2", False), ("GF p2", True)])
def test_solve_json_answers_the_paper(spec: str, realizable: bool, tmp_path: Path) -> None:
    """Section VI's answers on Figure 1, and an answer object whose parts agree: the final
    partition partitions the target's locations (fewer blocks than locations, as the
    paper's 11 of 22), each round refines the one before, the abstract game is the last
    round's, and the strategy or counterexample written checks out with ``verify``."""
    out_file = tmp_path / "strategy.json"
    proc = run_cli(
        "solve", PAPER5X5, "--spec", spec, "--json", "--strategy-out", out_file, "--no-antichains"
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    answer = json.loads(lines[0])
    assert answer["realizable"] is realizable
    assert isinstance(answer["iterations"], int) and isinstance(answer["seconds"], float)
    n_target = len(reference()["target"]["moves"])
    blocks = answer["partition"]
    assert sorted(t for block in blocks for t in block) == list(range(n_target))
    assert answer["partition_size"] == len(blocks) < n_target
    rounds = answer["rounds"]
    assert len(rounds) == answer["iterations"] + 1
    assert [r["realizable"] for r in rounds] == [False] * answer["iterations"] + [realizable]
    assert [r["blocks"] for r in rounds] == sorted({r["blocks"] for r in rounds})
    assert rounds[0]["blocks"] == 1 and rounds[-1]["blocks"] == len(blocks)
    states = answer["abstract_game"]
    assert states["belief_states"] == rounds[-1]["abstract_states"]
    assert states["agent_states"] == rounds[-1]["agent_states"]
    assert states["edges"] == rounds[-1]["edges"]
    assert states["states"] == states["belief_states"] + states["agent_states"]
    assert set(answer["time"]) == {"build", "solve", "analyse", "refine", "exact"}
    assert answer["path"] in {"refinement", "exact"}
    assert out_file.exists() is realizable
    if realizable:
        assert len(json.loads(out_file.read_text())["nodes"]) == answer["strategy_nodes"]
        checked = out_file
    else:
        assert answer["iterations"] == 1  # "after one refinement" (Section VI)
        cex = answer["counterexample"]
        assert cex["nodes"][cex["initial"]]["agent"] == reference()["agent"]["initial"]
        checked = write(tmp_path, "counterexample.json", proc.stdout)
    verify = run_cli("verify", PAPER5X5, checked, "--spec", spec)
    assert verify.returncode == 0, verify.stdout + verify.stderr
    assert verify.stdout.startswith("OK")


def test_a_gf_spec_is_solved_on_antichains_and_its_strategy_checks_out(tmp_path: Path) -> None:
    """Case study 1 from the default partition: refinement has no answer within its first
    second, the antichains have one (the finest partition, the family's maximal beliefs
    as its states), a strategy `verify` accepts."""
    world, spec = WORLDS / "case1.yaml", "GF p1 & GF goal"
    out_file = tmp_path / "strategy.json"
    proc = run_cli("solve", world, "--spec", spec, "--json", "--strategy-out", out_file)
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    assert answer["realizable"] is True and answer["path"] == "antichains"
    n_target = len(json.loads(run_cli("export", world).stdout)["target"]["moves"])
    assert answer["partition_size"] == n_target and answer["iterations"] == 0
    assert answer["abstract_game"]["belief_states"] > 0
    assert len(json.loads(out_file.read_text())["nodes"]) == answer["strategy_nodes"]
    verify = run_cli("verify", world, out_file, "--spec", spec)
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_solve_with_a_partition_file(tmp_path: Path) -> None:
    n = len(reference()["target"]["moves"])
    part = write(tmp_path, "p.json", [list(range(0, 10)), list(range(10, n))])
    proc = run_cli("solve", PAPER5X5, "--spec", "G p5", "--partition", part, "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["rounds"][0]["blocks"] == 2


def game_with(change: Any) -> dict[str, Any]:
    data = copy.deepcopy(reference())
    change(data)
    return data


BAD_GAMES = {
    "malformed": ('{"format": "surveillance-game/1", "agent": ', "malformed JSON"),
    "missing": ({"format": "surveillance-game/1", "agent": {}}, "target: missing field"),
    "format": (game_with(lambda d: d.update(format="surveillance-game/9")), "format: expected"),
    "empty_moves": (
        game_with(lambda d: d["agent"]["moves"].__setitem__(1, [])),
        "agent.moves[1]: empty move list",
    ),
    "range": (
        game_with(lambda d: d["target"]["moves"].__setitem__(0, [99])),
        "target.moves[0][0]: location 99 out of range",
    ),
    "visible_length": (
        game_with(lambda d: d["visible"].pop()),
        "visible: expected 22 entries",
    ),
    "initial": (
        game_with(lambda d: d["agent"].__setitem__("initial", "four")),
        "agent.initial: expected an int",
    ),
    "label_range": (
        game_with(lambda d: d["agent"]["labels"].__setitem__("goal", [22])),
        "agent.labels.goal[0]: location 22 out of range",
    ),
    "label_name": (
        game_with(lambda d: d["agent"]["labels"].__setitem__("p5", [1])),
        "agent.labels.p5: a label must be a NAME",
    ),
}


@pytest.mark.parametrize("case", list(BAD_GAMES))
def test_bad_game_files_exit_2_with_one_line(case: str, tmp_path: Path) -> None:
    data, expected = BAD_GAMES[case]
    path = write(tmp_path, "game.json", data)
    proc = run_cli("solve", path, "--spec", "G p1", "--json")
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert expected in lines[0]
    assert str(path) in lines[0]


def test_missing_game_file(tmp_path: Path) -> None:
    proc = run_cli("solve", tmp_path / "nope.json", "--spec", "G p1")
    assert proc.returncode == 2
    assert "cannot read game file" in proc.stderr


BAD_SPECS = {
    "Gp5": "unexpected token 'Gp5'",
    "G p5 &": "unexpected end",
    "G p0": "'p0': a surveillance predicate needs K >= 1",
    "GF p2 -> G p5": "assumption 'GF p2' is not allowed",
    "G p5 )": "unexpected character ')'",
    "GF goal": "unknown agent label 'goal'",
    "GF den -> G p5": "unknown target label 'den'",
    "G !p5": "cannot be negated",
    "": "empty specification",
    "G p5 GF p2": "unexpected token 'GF', expected '&'",
}


@pytest.mark.parametrize("spec", list(BAD_SPECS))
def test_bad_specs_exit_2_naming_the_token(spec: str) -> None:
    proc = run_cli("solve", PAPER5X5, "--spec", spec)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert BAD_SPECS[spec] in lines[0]


BAD_PARTITIONS = {
    "overlap": ([[0, 1, 2], [2, *range(3, 22)]], "location 2 is also in block 0 (blocks overlap)"),
    "cover": ([list(range(0, 10)), list(range(10, 21))], "does not cover target locations 21"),
    "range": ([list(range(22)), [22]], "22 is not a target location"),
    "empty": ([list(range(22)), []], "expected a non-empty list"),
    "json": ("[[0, 1", "malformed JSON"),
}


@pytest.mark.parametrize("case", list(BAD_PARTITIONS))
def test_bad_partitions_exit_2(case: str, tmp_path: Path) -> None:
    data, expected = BAD_PARTITIONS[case]
    path = write(tmp_path, "part.json", data)
    proc = run_cli("solve", PAPER5X5, "--spec", "G p5", "--partition", path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert expected in lines[0]


def test_bad_arguments_exit_2_in_one_line() -> None:
    proc = run_cli("solve", PAPER5X5)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "--spec" in proc.stderr


@pytest.fixture(scope="module")
def g_p5_strategy(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("strategy") / "s.json"
    proc = run_cli("solve", PAPER5X5, "--spec", "G p5", "--strategy-out", out)
    assert proc.returncode == 0, proc.stderr
    data: dict[str, Any] = json.loads(out.read_text())
    return data


def verify(
    tmp_path: Path, strategy: dict[str, Any], spec: str, game: Path = PAPER5X5
) -> dict[str, Any]:
    path = write(tmp_path, "broken.json", strategy)
    proc = run_cli("verify", game, path, "--spec", spec, "--json")
    assert proc.returncode in (0, 1), proc.stderr
    verdict: dict[str, Any] = json.loads(proc.stdout)
    assert (proc.returncode == 0) is verdict["ok"]
    return verdict


def test_verify_accepts_the_strategy(g_p5_strategy: dict[str, Any], tmp_path: Path) -> None:
    assert verify(tmp_path, g_p5_strategy, "G p5")["ok"]


def test_verify_rejects_a_missing_observation(
    g_p5_strategy: dict[str, Any], tmp_path: Path
) -> None:
    broken = copy.deepcopy(g_p5_strategy)
    row = broken["next"][broken["initial"]]
    row.pop(sorted(row)[0])
    verdict = verify(tmp_path, broken, "G p5")
    assert verdict["kind"] == "observation"
    assert verdict["play"][0]["node"] == broken["initial"]


def test_verify_rejects_an_illegal_move(g_p5_strategy: dict[str, Any], tmp_path: Path) -> None:
    broken = copy.deepcopy(g_p5_strategy)
    moves = broken["game"]["agent"]["moves"]
    a0 = broken["nodes"][broken["initial"]]["agent"]
    far = next(n for n, node in enumerate(broken["nodes"]) if node["agent"] not in moves[a0])
    row = broken["next"][broken["initial"]]
    row[sorted(row)[0]] = far
    verdict = verify(tmp_path, broken, "G p5")
    assert verdict["kind"] == "move"


def test_verify_rejects_a_belief_that_is_too_small(
    g_p5_strategy: dict[str, Any], tmp_path: Path
) -> None:
    broken = copy.deepcopy(g_p5_strategy)
    first = broken["next"][broken["initial"]]["unseen"]
    broken["nodes"][first]["belief"] = {"blocks": []}
    verdict = verify(tmp_path, broken, "G p5")
    assert verdict["kind"] == "belief"
    assert verdict["play"][-1]["node"] == first


def test_verify_rejects_a_safety_violation(g_p5_strategy: dict[str, Any], tmp_path: Path) -> None:
    verdict = verify(tmp_path, g_p5_strategy, "G p2")
    assert verdict["kind"] == "safety"
    assert "G p2" in verdict["message"]
    assert len(verdict["play"]) >= 2


def test_verify_rejects_a_buchi_violation(g_p5_strategy: dict[str, Any], tmp_path: Path) -> None:
    visited = {node["agent"] for node in g_p5_strategy["nodes"]}
    never = next(a for a in range(len(reference()["agent"]["moves"])) if a not in visited)
    game = reference()
    game["agent"]["labels"] = {"goal": [never]}
    game_path = write(tmp_path, "goal.json", game)
    strategy = copy.deepcopy(g_p5_strategy)
    strategy["game"] = game
    verdict = verify(tmp_path, strategy, "G p5 & GF goal", game_path)
    assert verdict["kind"] == "buchi"
    assert verdict["cycle"]


def test_verify_rejects_a_strategy_for_another_game(
    g_p5_strategy: dict[str, Any], tmp_path: Path
) -> None:
    other = game_with(lambda d: d["target"]["moves"].__setitem__(0, [0]))
    game_path = write(tmp_path, "other.json", other)
    path = write(tmp_path, "s.json", g_p5_strategy)
    proc = run_cli("verify", game_path, path, "--spec", "G p5")
    assert proc.returncode == 2
    assert "the embedded game is not" in proc.stderr


def test_verify_rejects_a_malformed_strategy_file(
    g_p5_strategy: dict[str, Any], tmp_path: Path
) -> None:
    broken = copy.deepcopy(g_p5_strategy)
    broken["nodes"][0]["agent"] = 99
    path = write(tmp_path, "s.json", broken)
    proc = run_cli("verify", PAPER5X5, path, "--spec", "G p5")
    assert proc.returncode == 2
    assert "nodes[0].agent: expected an agent location" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def open_world(tmp_path: Path, side: int) -> Path:
    """An open square world with unlimited sight: its games are large from the start."""
    rows = ["." * side for _ in range(side)]
    rows[0] = "A" + "." * (side - 2) + "T"
    text = "format: surveillance-world/1\nname: open\nmap: |\n" + "".join(f"  {r}\n" for r in rows)
    text += "agent: {speed: 2, may_stay: true}\ntarget: {speed: 1, may_stay: true}\n"
    path = tmp_path / "open.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [("--time-limit", "1", "no answer within 1 s"), ("--max-states", "20000", "--max-states")],
)
def test_a_limit_inside_the_first_round_ends_with_json_and_exit_3(
    tmp_path: Path, option: str, value: str, message: str
) -> None:
    """The first round's game alone outgrows the limit: stopped inside it, not after."""
    world = open_world(tmp_path, 40)
    out_file = tmp_path / "strategy.json"
    proc = run_cli(
        *("solve", world, "--spec", "GF p1", "--json", option, value),
        *("--strategy-out", out_file, "--no-antichains"),
    )
    assert proc.returncode == 3, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    answer = json.loads(lines[0])
    assert answer["realizable"] is None
    assert message in answer["limit"]
    # which game grew, and in which phase
    assert "game" in answer["limit"] and "(phase: build)" in answer["limit"], answer["limit"]
    assert answer["rounds"] == []  # no round finished
    assert answer["phase"] == "build"
    if option == "--max-states":  # past the bound by construction; a clock may stop at 0
        assert answer["states_so_far"] > int(value)
    else:
        assert isinstance(answer["states_so_far"], int)
    assert proc.stderr.strip().splitlines() == [f"surveillance_synth: {answer['limit']}"]
    assert not out_file.exists()


def test_a_memory_bound_stops_a_solve_with_its_peak_and_the_game_that_grew() -> None:
    """Issue 20: ``--max-memory`` is checked inside the phases like the time limit; the
    answer (and a solve within the bound) gives the peak."""
    case1 = WORLDS / "case1.yaml"
    whole = run_cli("solve", case1, "--json")
    assert whole.returncode == 0, whole.stderr
    peak = json.loads(whole.stdout)["peak_memory_mb"]
    assert peak > 0
    bound = peak / 2  # below what this solve needs, above the interpreter's own
    proc = run_cli("solve", case1, "--json", "--max-memory", f"{bound:.0f}")
    assert proc.returncode == 3, proc.stderr
    answer = json.loads(proc.stdout)
    assert answer["realizable"] is None and f"--max-memory {bound:.0f} MB" in answer["limit"]
    assert "game" in answer["limit"] and answer["peak_memory_mb"] > bound
    assert proc.stderr.strip().splitlines() == [f"surveillance_synth: {answer['limit']}"]


def test_limits_must_be_positive(tmp_path: Path) -> None:
    for option in ("--time-limit", "--max-states", "--max-rounds", "--max-memory"):
        proc = run_cli("solve", PAPER5X5, "--spec", "G p5", option, "0")
        assert proc.returncode == 2
        assert proc.stderr.count("\n") == 1 and option in proc.stderr


def test_progress_line_on_a_terminal_only(tmp_path: Path) -> None:
    """On a pseudo-terminal the solve draws its status line; into a pipe it says nothing."""
    import os
    import pty
    import subprocess
    import sys

    world = open_world(tmp_path, 12)
    args = [sys.executable, "-m", "surveillance_synth", "solve", str(world), "--spec", "G p20"]
    quiet = subprocess.run(args, capture_output=True, text=True, timeout=300, check=False)
    assert quiet.returncode == 0 and quiet.stderr == ""
    leader, follower = pty.openpty()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=follower, text=True)
    os.close(follower)
    drawn = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:
            break
        if not chunk:
            break
        drawn += chunk
    assert proc.wait(timeout=300) == 0
    os.close(leader)
    text = drawn.decode(errors="replace")
    assert "solve: round 1, 1 blocks" in text
    assert "states" in text and " s" in text


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [
        ("binary.json", b"\x00\xff\xfe\x10 not text", "not UTF-8 text"),
        ("binary.yaml", b"format: surveillance-world/1\nname: \xff\n", "not UTF-8 text"),
        ("empty.yaml", b"format: surveillance-world/1\nname:\n", "name: expected text"),
        ("date.yaml", b"format: surveillance-world/1\nname: 2001-02-30\n", "plain YAML value"),
        ("tag.yaml", b"format: surveillance-world/1\nname: !!python/name:os.system\n", "tag"),
    ],
)
def test_undecodable_or_unconstructible_input_is_one_line(
    tmp_path: Path, name: str, content: bytes, expected: str
) -> None:
    """Bytes that are not UTF-8 and YAML values that do not construct: exit 2, one line."""
    path = tmp_path / name
    path.write_bytes(content)
    proc = run_cli("solve", path, "--spec", "G p5")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert expected in proc.stderr and str(path) in proc.stderr


def test_solve_takes_the_world_files_spec_when_none_is_given() -> None:
    """Issue 13: ``solve WORLD`` said ``required: --spec`` though the world has one."""
    proc = run_cli("solve", WORLDS / "case1.yaml", "--partition", "p7", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["spec"] == "GF p1 & GF goal"
    proc = run_cli("solve", PAPER5X5)  # a game file has no spec of its own
    assert proc.returncode == 2 and "--spec: required" in proc.stderr
    assert proc.stderr.count("\n") == 1


@pytest.mark.parametrize("form", ["G p{K}", "GF p{K}"])
def test_kstar_is_the_least_k_and_both_answers_are_proofs(form: str, tmp_path: Path) -> None:
    """Issue 13: ``kstar`` finds the least K and proves it both ways (CONTRACT §6 sight)."""
    from surveillance_synth.check.kstar import spec_at
    from surveillance_synth.model.game import load_game
    from surveillance_synth.refinement.loop import synthesize

    game = load_game(PAPER5X5)
    least = next(
        k for k in range(1, game.n_target + 1) if synthesize(game, spec_at(form, k)).realizable
    )
    strategy, cex = tmp_path / "s.json", tmp_path / "c.json"
    proc = run_cli(
        "kstar", PAPER5X5, "--spec-form", form, "--json",
        "--strategy-out", strategy, "--counterexample-out", cex,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    assert answer["k_star"] == least and answer["proved"] is True
    assert answer["strategy"]["verified"] is True and answer["strategy"]["k"] == least
    at = form.replace("{K}", str(least))
    assert run_cli("verify", PAPER5X5, strategy, "--spec", at).returncode == 0
    if least > 1:
        below = form.replace("{K}", str(least - 1))
        assert answer["counterexample"]["verified"] is True
        verdict = run_cli("verify", PAPER5X5, cex, "--spec", below)
        assert verdict.returncode == 0 and verdict.stdout.startswith("OK"), verdict.stdout
        # the same counterexample does not refute the spec at K*
        assert run_cli("verify", PAPER5X5, cex, "--spec", at).returncode == 1
    else:
        assert answer["counterexample"] is None and not cex.exists()


@pytest.mark.parametrize(
    ("form", "expected"),
    [("G p5", "no {K}"), ("G goal & {K}", "p{K}"), ("G p{K} & GF nolabel", "nolabel")],
)
def test_kstar_refuses_a_bad_form_in_one_line(form: str, expected: str) -> None:
    proc = run_cli("kstar", PAPER5X5, "--spec-form", form)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and expected in proc.stderr


def test_kstar_from_a_partition_of_the_world_gives_the_same_least_k(tmp_path: Path) -> None:
    """``--partition`` starts every check from it; the least K does not depend on it."""
    world = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds" / "paper5x5.yaml"
    plain = json.loads(run_cli("kstar", world, "--json").stdout)
    proc = run_cli("kstar", world, "--partition", "columns", "--json")
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    assert answer["k_star"] == plain["k_star"] and answer["proved"] is True
    # every check started from the 2 column blocks, not from the default partition
    assert all(c["initial_blocks"] == 2 for c in answer["checks"]), answer["checks"]
    assert all(c["initial_blocks"] == 1 for c in plain["checks"]), plain["checks"]
    bad = run_cli("kstar", world, "--partition", "nonesuch")
    assert bad.returncode == 2 and "neither a file nor a partition" in bad.stderr


@pytest.mark.parametrize(
    ("verb", "option"),
    [("solve", "--strategy-out"), ("kstar", "--strategy-out"), ("kstar", "--counterexample-out")],
)
def test_an_output_onto_the_game_is_refused_and_the_game_kept(
    tmp_path: Path, verb: str, option: str
) -> None:
    game = tmp_path / "paper.json"
    game.write_bytes(PAPER5X5.read_bytes())
    alias = tmp_path / "alias.json"
    alias.symlink_to(game)
    for out in (game, alias):
        proc = run_cli(
            verb,
            game,
            "--spec" if verb == "solve" else "--spec-form",
            "G p5" if verb == "solve" else "G p{K}",
            option,
            out,
        )
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and option in lines[0], proc.stderr
        assert "one of this command's inputs" in lines[0]
        assert game.read_bytes() == PAPER5X5.read_bytes()


def test_a_partition_file_is_an_input_too(tmp_path: Path) -> None:
    blocks = tmp_path / "blocks.json"
    blocks.write_text(json.dumps([list(range(22))]))
    kept = blocks.read_bytes()
    proc = run_cli(
        "solve", PAPER5X5, "--spec", "G p5", "--partition", blocks, "--strategy-out", blocks
    )
    assert proc.returncode == 2, proc.stderr
    assert "--strategy-out" in proc.stderr and "inputs" in proc.stderr
    assert blocks.read_bytes() == kept


def test_control_characters_of_an_output_path_are_escaped(tmp_path: Path) -> None:
    out = tmp_path / "s\x1b]0;owned\x07.json"
    proc = run_cli("solve", PAPER5X5, "--spec", "G p5", "--strategy-out", out)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file()
    assert "\x1b" not in proc.stdout + proc.stderr and "\x07" not in proc.stdout + proc.stderr
    assert "\\x1b]0;owned\\x07.json" in proc.stdout


def test_a_failed_verify_names_cells_by_row_col_and_metres_in_a_world(tmp_path: Path) -> None:
    """Issue 19: user-facing failures named cells by internal index only."""
    world = Path(__file__).resolve().parents[1] / "surveillance_synth/worlds/paper5x5.yaml"
    strategy = tmp_path / "p5.json"
    assert run_cli("solve", world, "--spec", "G p5", "--strategy-out", strategy).returncode == 0
    proc = run_cli("verify", world, strategy, "--spec", "G p3")
    assert proc.returncode == 1 and proc.stdout.startswith("FAILED (safety)"), proc.stdout
    first = proc.stdout.splitlines()[0]
    assert "(row " in first and " m)" in first, first
    # the agent's start, cell (0, 4) of the 5x5 map: centre (4.5, 4.5) m
    assert "agent 4 (row 0, col 4; 4.5, 4.5 m)" in proc.stdout
    # JSON keeps the indices the contract has
    verdict = json.loads(run_cli("verify", world, strategy, "--spec", "G p3", "--json").stdout)
    assert all(isinstance(step["agent"], int) for step in verdict["play"])


@pytest.mark.parametrize(
    ("bracket", "expected"),
    [
        (("1", "2"), "G p2 is unrealizable: 2 is no upper end"),
        (("5", "9"), "G p4 is realizable: 5 is no lower end"),
        (("9", "3"), "expected 1 <= LO <= HI"),
        (("0", "3"), "expected 1 <= LO <= HI"),
    ],
)
def test_kstar_refuses_a_bracket_whose_ends_do_not_hold(
    bracket: tuple[str, str], expected: str
) -> None:
    proc = run_cli("kstar", PAPER5X5, "--bracket", *bracket)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert expected in proc.stderr and proc.stderr.count("\n") == 1


def test_kstar_from_a_bracket_checks_inside_it_and_proves_both_ends() -> None:
    whole = json.loads(run_cli("kstar", PAPER5X5, "--json").stdout)
    proc = run_cli("kstar", PAPER5X5, "--json", "--bracket", "2", "6")
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    assert answer["k_star"] == whole["k_star"] and answer["proved"] is True
    assert {c["k"] for c in answer["checks"]} <= set(range(1, 7))
