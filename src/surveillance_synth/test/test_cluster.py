"""Regions and kstar on a real Dask cluster (check/cluster.py): a scheduler and two worker
processes started here on 127.0.0.1 with Dask's own commands, ended by their PIDs.

The answers and proofs on the cluster are the local ones; a worker killed in the middle of
a task leaves the answer unchanged; a scheduler killed mid-run is one line, exit 2, and the
proofs written before stay. No timings are asserted; readiness is polled.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from dask_testlib import DaskCluster, dask_cluster, wait_for

from synth_testlib import HALL_MAP, files_under, one_line_refusal, run_cli

#: a map whose whole game takes seconds to solve (a K's check: about a second or more)
BIG = """\
format: surveillance-world/1
name: big
map: |
  A.......#.........
  ........#.........
  ...##.......##....
  ........#.........
  ........#.....#...
  ....#...#.........
  ........#....##...
  ...##.......#.....
  ........#........T
target: {speed: 2, may_stay: true}
sensor: {range: 3}
"""
#: the same map as two regions: a corner of four cells (quick) and the rest (slow)
SPLIT = BIG.replace(
    "target:",
    """regions: |
  aabbbbbb#bbbbbbbbb
  aabbbbbb#bbbbbbbbb
  bbb##bbbbbbb##bbbb
  bbbbbbbb#bbbbbbbbb
  bbbbbbbb#bbbbb#bbb
  bbbb#bbb#bbbbbbbbb
  bbbbbbbb#bbbb##bbb
  bbb##bbbbbbb#bbbbb
  bbbbbbbb#bbbbbbbbb
target:""",
)
SMALL = HALL_MAP + "target: {speed: 2, may_stay: true}\nsensor: {range: 4}\n"


@pytest.fixture(scope="module")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DaskCluster]:
    with dask_cluster(tmp_path_factory.mktemp("dask")) as cluster:
        yield cluster


#: a counterexample file's figures of the run that found it (its time and memory)
RUN_FIGURES = ("seconds", "time", "peak_memory_mb")


def proofs_in(folder: Path) -> dict[str, Any]:
    """The proof files of ``folder``: games and strategies byte for byte, counterexamples
    without the figures of the run that found them (the outputs' manifest left out)."""
    out: dict[str, Any] = {}
    for name, data in files_under(folder).items():
        if name.endswith(".surveillance-outputs.json"):
            continue
        if "counterexample" in name or name.startswith("cex"):
            cex = {k: v for k, v in json.loads(data).items() if k not in RUN_FIGURES}
            cex["rounds"] = [
                {k: v for k, v in r.items() if k not in RUN_FIGURES} for r in cex["rounds"]
            ]
            out[name] = cex
        else:
            out[name] = data
    return out


def solved(*args: str | Path) -> dict[str, Any]:
    proc = run_cli(*args, "--json", "--max-memory", "1500", timeout=900)
    assert proc.returncode == 0, proc.stderr
    answer: dict[str, Any] = json.loads(proc.stdout)
    return answer


def bounds(answer: dict[str, Any]) -> list[tuple[Any, ...]]:
    return [
        (r["region"], r["k_star"], r["k_lower"], r["k_upper"], r["proved"])
        for r in answer["regions"]
    ]


def test_regions_on_two_workers_give_the_local_bounds_and_proofs(
    shared: DaskCluster, tmp_path: Path
) -> None:
    world = tmp_path / "big.yaml"
    world.write_text(BIG)
    runs = {
        "here": ("--jobs", "1"),
        "local cluster": ("--jobs", "2"),
        "two workers": ("--scheduler", shared.address),
    }
    answers, proofs = {}, {}
    for name, how in runs.items():
        folder = tmp_path / name.replace(" ", "-")
        folder.mkdir()
        answers[name] = solved(
            "regions", world, "--count", "3", "--kstar", *how, "--proof-dir", folder
        )
        proofs[name] = proofs_in(folder)
    assert all(r["proved"] and r["k_star"] for r in answers["here"]["regions"])
    for name in runs:
        assert bounds(answers[name]) == bounds(answers["here"]), name
        assert answers[name]["team_bound"] == answers["here"]["team_bound"], name
        assert proofs[name] == proofs["here"], name
    # the chosen cut's three regions: game, strategy, counterexample each; and the search
    assert sorted(proofs["here"]) == sorted(
        [
            f"region-{r}.{kind}.json"
            for r in "abc"
            for kind in ("game", "strategy", "counterexample")
        ]
        + ["search.json"]
    )


def kstar_files(world: Path, folder: Path, *how: str) -> tuple[dict[str, Any], dict[str, Any]]:
    folder.mkdir()
    answer = solved(
        "kstar",
        world,
        *how,
        "--strategy-out",
        folder / "strategy.json",
        "--counterexample-out",
        folder / "cex.json",
    )
    return answer, proofs_in(folder)


def test_kstar_on_two_workers_gives_the_bisection_answer_and_proofs(
    shared: DaskCluster, tmp_path: Path
) -> None:
    world = tmp_path / "hall.yaml"
    world.write_text(SMALL)
    here, here_files = kstar_files(world, tmp_path / "here")
    assert here["k_star"] is not None and here["proved"]
    for name, how in {"local": ("--jobs", "2"), "cluster": ("--scheduler", shared.address)}.items():
        answer, files = kstar_files(world, tmp_path / name, *how)
        for key in ("k_star", "k_lower", "k_upper", "proved"):
            assert answer[key] == here[key], (name, key)
        assert answer["strategy"]["verified"] and answer["counterexample"]["verified"]
        assert files == here_files, name
        # a K the bisection checked is checked by the k-ary search too, or settled by it
        assert {c["k"] for c in answer["checks"]} >= {here["k_star"], here["k_star"] - 1}


def test_the_k_ary_search_takes_a_bracket_and_a_time_limit(
    shared: DaskCluster, tmp_path: Path
) -> None:
    world = tmp_path / "hall.yaml"
    world.write_text(SMALL)
    here = solved("kstar", world)
    k = here["k_star"]
    on = ("--scheduler", shared.address)
    bracketed = solved("kstar", world, *on, "--bracket", str(k - 3), str(k + 3))
    assert (bracketed["k_star"], bracketed["proved"]) == (k, True)
    wrong = run_cli("kstar", world, *on, "--bracket", str(k + 1), str(k + 2))
    one_line_refusal(wrong, "surveillance_synth", "--bracket", f"G p{k}", "no lower end")
    big = tmp_path / "big.yaml"
    big.write_text(BIG)
    stopped = run_cli("kstar", big, *on, "--time-limit", "1", "--json", "--max-memory", "1500")
    assert stopped.returncode == 3, stopped.stderr
    answer = json.loads(stopped.stdout)
    assert answer["limit"] is not None and answer["k_star"] is None
    for proof in (answer["strategy"], answer["counterexample"]):
        assert proof is None or proof["verified"]


def test_k_ary_rounds_split_the_bracket_and_one_worker_bisects() -> None:
    from surveillance_synth.check.parallel_kstar import spread

    for lo in range(1, 30):
        for hi in range(lo, 40):
            assert spread(lo, hi, 1) == ([] if lo == hi else [(lo + hi) // 2])
            for n in (2, 3, 5):
                ks = spread(lo, hi, n)
                assert ks == sorted(set(ks)) and all(lo <= x < hi for x in ks)
                assert len(ks) == min(n, hi - lo)


def test_a_worker_killed_mid_task_leaves_the_answer_unchanged(tmp_path: Path) -> None:
    world = tmp_path / "big.yaml"
    world.write_text(BIG)
    here, here_files = kstar_files(world, tmp_path / "here")
    with dask_cluster(tmp_path / "dask") as cluster:
        pids = cluster.worker_pids()
        assert sorted(pids.values()) == sorted(p.pid for p in cluster.workers)
        out = tmp_path / "cluster"
        out.mkdir()
        run = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "surveillance_synth",
                "kstar",
                str(world),
                "--json",
                "--scheduler",
                cluster.address,
                "--max-memory",
                "1500",
                "--strategy-out",
                str(out / "strategy.json"),
                "--counterexample-out",
                str(out / "cex.json"),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            busy = wait_for("a task running on a worker", lambda: _busy(cluster))
            victim = pids[busy]
            os.kill(victim, 9)  # one of this test's worker processes, by its PID
            wait_for("the scheduler to drop the killed worker", lambda: _gone(cluster, busy))
            stdout, stderr = run.communicate(timeout=900)
        finally:
            if run.poll() is None:
                os.kill(run.pid, 9)
                run.wait()
        assert run.returncode == 0, stderr
        answer = json.loads(stdout)
        assert [p.pid for p in cluster.workers if p.poll() is not None] == [victim]
    for key in ("k_star", "k_lower", "k_upper", "proved"):
        assert answer[key] == here[key], key
    assert proofs_in(out) == here_files


def _busy(cluster: DaskCluster) -> str | None:
    """A worker with a task running now (its address), if any."""
    return next((w for w, keys in cluster.client.processing().items() if keys), None)


def _gone(cluster: DaskCluster, worker: str) -> bool:
    return worker not in cluster.client.scheduler_info(n_workers=-1)["workers"]


def test_a_scheduler_killed_mid_run_is_one_line_and_the_proofs_stay(tmp_path: Path) -> None:
    world = tmp_path / "split.yaml"
    world.write_text(SPLIT)
    proofs = tmp_path / "proofs"
    proofs.mkdir()
    with dask_cluster(tmp_path / "dask") as cluster:
        run = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "surveillance_synth",
                "regions",
                str(world),
                "--kstar",
                "--scheduler",
                cluster.address,
                "--max-memory",
                "1500",
                "--proof-dir",
                str(proofs),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            corner = proofs / "region-a.strategy.json"
            wait_for("region a's proofs", lambda: corner.exists() and _busy(cluster))
            written = proofs_in(proofs)
            os.kill(cluster.scheduler.pid, 9)
            stdout, stderr = run.communicate(timeout=600)
        finally:
            if run.poll() is None:
                os.kill(run.pid, 9)
                run.wait()
    done = subprocess.CompletedProcess(run.args, run.returncode, stdout, stderr)
    one_line_refusal(done, "surveillance_synth", cluster.address, "went away")
    assert "region-b.strategy.json" not in written
    assert proofs_in(proofs) == written  # region a's game and strategy kept (K* 1: no cex)
    assert set(written) == {"region-a.game.json", "region-a.strategy.json"}
    manifest = json.loads((proofs / ".surveillance-outputs.json").read_text())
    assert set(manifest["files"]) == set(written)  # this command's, for the next run
    game = proofs / "region-a.game.json"
    k = json.loads((proofs / "region-a.strategy.json").read_text())["spec"].removeprefix("G p")
    ok = run_cli("verify", game, corner, "--spec", f"G p{k}")
    assert ok.returncode == 0 and ok.stdout.startswith("OK"), ok.stdout + ok.stderr


@pytest.mark.parametrize(
    ("address", "words"),
    [
        ("nonsense", ("--scheduler", "nonsense")),
        ("http://127.0.0.1:8786", ("--scheduler",)),
        ("127.0.0.1:99999", ("--scheduler", "port")),
    ],
)
def test_a_bad_scheduler_address_is_one_line(
    tmp_path: Path, address: str, words: tuple[str, ...]
) -> None:
    world = tmp_path / "hall.yaml"
    world.write_text(SMALL)
    for verb in (("regions", world, "--count", "2", "--kstar"), ("kstar", world)):
        done = run_cli(*verb, "--scheduler", address)
        one_line_refusal(done, "surveillance_synth", *words)


def test_an_unreachable_scheduler_is_one_line(tmp_path: Path) -> None:
    import socket

    with socket.socket() as sock:  # a port bound here that listens to nobody
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        world = tmp_path / "hall.yaml"
        world.write_text(SMALL)
        done = run_cli("kstar", world, "--scheduler", f"127.0.0.1:{port}")
    one_line_refusal(done, "surveillance_synth", f"tcp://127.0.0.1:{port}", "cannot reach")


def test_one_synthesis_on_the_cluster_is_the_local_one_proved_here(shared: DaskCluster) -> None:
    from surveillance_synth import parse_spec, synthesize
    from surveillance_synth.check.cluster import synthesize_on
    from surveillance_synth.formats.world_file import parse_world
    from surveillance_synth.refinement.loop import RoundLimitError

    game = parse_world(SMALL, "hall.yaml").to_game()
    for text in ("G p34", "G p33"):
        spec = parse_spec(text)
        here = synthesize(game, spec)
        there = synthesize_on(shared.address, game, spec, max_memory=1500 * 2**20)
        assert there.realizable == here.realizable, text
        if here.strategy is not None:
            assert there.strategy is not None
            assert there.strategy.to_json() == here.strategy.to_json()
        else:
            assert there.to_json()["counterexample"] == here.to_json()["counterexample"]
    with pytest.raises(RoundLimitError):  # the worker's limit comes back as the limit
        synthesize_on(shared.address, game, parse_spec("G p34"), max_states=10)


def test_a_tasks_memory_bound_starts_at_the_task_not_at_an_earlier_peak() -> None:
    """A worker runs task after task: each starts its peak afresh (reset_peak_memory)."""
    import subprocess as sp

    code = (
        "import mmap\n"
        "from surveillance_synth.refinement.budget import peak_memory, reset_peak_memory\n"
        "m = mmap.mmap(-1, 1500 * 2**20)\n"
        "for i in range(0, len(m), 4096): m[i] = 1\n"
        "m.close()\n"  # unmapped: the 1500 MB are no longer resident
        "before = peak_memory(); reset_peak_memory(); after = peak_memory()\n"
        "print(before // 2**20, after // 2**20)\n"
    )
    done = sp.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    before, after = map(int, done.stdout.split())
    assert before >= 1500 and after < 500, (before, after)


def test_a_programs_peak_is_its_own_not_its_parents_before_exec() -> None:
    """``ru_maxrss`` keeps the peak of the process before ``exec`` (a big test runner or
    node that starts a synthesis); the peak a ``--max-memory`` bound is held to is the
    program's own."""
    import subprocess as sp

    child = (
        "import resource\n"
        "from surveillance_synth.refinement.budget import peak_memory\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024,"
        " peak_memory() // 2**20, peak_memory(2**40) // 2**20)\n"
    )
    parent = (
        "import mmap, os, sys\n"
        "m = mmap.mmap(-1, 1500 * 2**20)\n"
        "for i in range(0, len(m), 4096): m[i] = 1\n"
        f"os.execv(sys.executable, [sys.executable, '-c', {child!r}])\n"
    )
    done = sp.run([sys.executable, "-c", parent], capture_output=True, text=True, check=True)
    inherited, own, cheap = map(int, done.stdout.split())
    assert inherited >= 1500 and own < 500, (inherited, own)
    assert cheap == inherited  # far under its bound, the check reads ru_maxrss only


def test_a_local_cluster_beside_a_taken_port_8787_warns_of_nothing() -> None:
    """Dask's HTTP server defaults to port 8787; another cluster on this machine may hold
    it, and its warning would be a second line of a one-line answer. Ours takes a free
    loopback port."""
    import socket
    import warnings

    from surveillance_synth.check.cluster import connected

    with socket.socket() as held:
        try:
            held.bind(("127.0.0.1", 8787))
            held.listen()
        except OSError:
            pass  # already taken by another run here: the same situation
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with connected(1) as cluster:
                assert cluster.threads == 1
    assert not [w for w in caught if "already in use" in str(w.message)], caught
