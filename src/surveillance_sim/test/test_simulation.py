"""The simulation core and the executor core in closed loop, without ROS."""

from __future__ import annotations

import functools
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from surveillance_msgs_py import exit_status
from surveillance_sim.simulator.simulated_game import (
    Simulation,
    make_policy,
)
from surveillance_synth.check.kstar import least_k
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.inputs import load_counterexample
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.refinement.loop import Result, synthesize
from surveillance_synth.runtime.evidence import StepPairing
from surveillance_synth.runtime.execution import Executor
from surveillance_synth.solve.strategy import Strategy

WORLDS = Path(__file__).resolve().parents[2] / "surveillance_synth/surveillance_synth/worlds"
WORLD = load_world(WORLDS / "paper5x5.yaml")
GAME = WORLD.to_game()
COORDS = [divmod(c, WORLD.grid.cols) for c in GAME.grid_cells()]


@functools.cache
def solve(spec: str) -> Result:
    return synthesize(GAME, parse_spec(spec))


def loop(
    policy_name: str, seed: int, steps: int = 150, **kw: object
) -> list[tuple[int, int, int | None, int]]:
    p5 = solve("G p5").strategy
    assert p5 is not None
    policy = make_policy(policy_name, GAME, seed, COORDS, **kw)  # type: ignore[arg-type]
    sim = Simulation(GAME, policy)
    ex = Executor(p5)
    r = sim.reset()
    ex.observe(0, r.agent, r.seen)
    trace = []
    for k in range(1, steps + 1):
        r = sim.advance()
        d = ex.observe(k, r.agent, r.seen)
        assert d is not None and d.exact_in_abstract and not d.faults
        assert ex.unknown(d) <= 5
        assert sim.apply(d.waypoint)
        trace.append((r.agent, r.target, r.seen, d.waypoint))
    return trace


@pytest.mark.parametrize("policy", ["random", "evasive", "goal"])
@pytest.mark.parametrize("seed", range(5))
def test_the_g_p5_strategy_holds_in_simulation(policy: str, seed: int) -> None:
    trace = loop(policy, seed, goal=[0])
    assert trace == loop(policy, seed, goal=[0])  # same seed, same run


def test_different_seeds_give_different_random_walks() -> None:
    assert loop("random", 1) != loop("random", 2)


def test_the_evasive_target_hides_when_it_can() -> None:
    policy = make_policy("evasive", GAME, 0, COORDS)
    for t in range(GAME.n_target):
        for a in range(GAME.n_agent):
            hidden = [u for u in GAME.target_moves[t] if not GAME.vis(a, u)]
            if hidden:
                assert not GAME.vis(a, policy.choose(t, a))


def test_the_goal_target_keeps_coming_back() -> None:
    policy = make_policy("goal", GAME, 4, COORDS, goal=[0])
    t, visits = GAME.target_initial, []
    for k in range(300):
        t = policy.choose(t, GAME.agent_initial)
        if t == 0:
            visits.append(k)
    assert len(visits) >= 10


def replay_against(tree: ConcreteCounterexample, strategy: Strategy) -> list[int]:
    """The exact unknown at each step of the replayed counterexample's depth, against the
    executor running ``strategy`` (the replay target never leaves the tree)."""
    depth = tree.depth()
    assert depth is not None
    policy = make_policy("replay", GAME, 0, COORDS, counterexample=tree)
    sim = Simulation(GAME, policy)
    ex = Executor(strategy)
    r = sim.reset()
    ex.observe(0, r.agent, r.seen)
    unknowns = []
    for k in range(1, depth + 1):
        r = sim.advance()
        d = ex.observe(k, r.agent, r.seen)
        assert d is not None
        unknowns.append(ex.unknown(d))
        sim.apply(d.waypoint)
    assert policy.deviations == 0  # type: ignore[attr-defined]
    return unknowns


def test_the_replayed_counterexample_breaks_p2_within_its_depth() -> None:
    p2 = solve("G p2")
    assert p2.counterexample is not None
    tree = ConcreteCounterexample.from_json(json.loads(json.dumps(p2.to_json())), GAME)
    p5 = solve("G p5").strategy
    assert p5 is not None
    unknowns = replay_against(tree, p5)
    assert max(unknowns) > 2


def test_a_counterexample_of_parts_of_beliefs_loads_and_is_replayed(tmp_path: Path) -> None:
    """The antichains' counterexample commits the target to parts of the agent's beliefs:
    it loads (its plays are plays of the game), and the replayed target, keeping to those
    parts, breaks p2 against the executor of G p5 within the tree's depth."""
    from surveillance_synth.solve.antichains import solve_by_antichains

    solution, proof = solve_by_antichains(GAME, parse_spec("G p2"), lambda: None)
    assert not solution.realizable and isinstance(proof, ConcreteCounterexample)
    whole = solve("G p2").counterexample
    assert whole is not None
    path = tmp_path / "parts.json"
    path.write_text(json.dumps(proof.to_json()))
    tree = load_counterexample(path, GAME)
    assert len(tree) < len(whole) and sum(map(int.bit_count, tree.beliefs)) < sum(
        map(int.bit_count, whole.beliefs)
    )
    p5 = solve("G p5").strategy
    assert p5 is not None
    assert max(replay_against(tree, p5)) > 2


def test_illegal_waypoints_are_refused_and_counted() -> None:
    sim = Simulation(GAME, make_policy("random", GAME, 0, COORDS))
    sim.advance()
    far = next(a for a in range(GAME.n_agent) if a not in GAME.agent_moves[sim.agent])
    before = sim.agent
    assert not sim.apply(far)
    assert sim.agent == before and sim.illegal == 1


def test_the_executor_counts_faults_and_resynchronises() -> None:
    p5 = solve("G p5").strategy
    assert p5 is not None
    ex = Executor(p5)
    d0 = ex.observe(0, GAME.agent_initial, GAME.target_initial)
    assert d0 is not None and d0.node == p5.initial
    assert ex.observe(0, GAME.agent_initial, None) is None
    assert ex.faults["stale_step"] == 1
    # a sighting no target move explains: the belief is put at that cell
    reach = ex.model.post(1 << GAME.target_initial)
    far = next(
        t for t in range(GAME.n_target) if GAME.vis(GAME.agent_initial, t) and not reach >> t & 1
    )
    d1 = ex.observe(1, GAME.agent_initial, far)
    assert d1 is not None
    assert "detection_outside_belief" in d1.faults and d1.exact == 1 << far
    # missed steps: the belief spreads, the node is lost, and the executor goes on from a
    # strategy node covering the exact belief if there is one (then exact ⊆ γ), else holds
    d5 = ex.observe(5, d1.waypoint, None)
    assert d5 is not None and "missed_steps" in d5.faults
    assert d5.resynced == (d5.node is not None)
    assert d5.exact_in_abstract == (d5.node is not None)


def test_bad_policy_names_and_missing_inputs_are_input_errors() -> None:
    with pytest.raises(InputError, match="policy"):
        make_policy("teleport", GAME, 0, COORDS)
    with pytest.raises(InputError, match="goal_label"):
        make_policy("goal", GAME, 0, COORDS)
    with pytest.raises(InputError, match="counterexample"):
        make_policy("replay", GAME, 0, COORDS)
    with pytest.raises(InputError, match="counterexample"):
        ConcreteCounterexample.from_json({"nodes": "x"}, GAME)


def _lose_three_steps(policy: str, seed: int, *, recover: bool) -> tuple[int | None, bool]:
    """A run whose steps 20-22 never reach the executor; when it is back on a strategy for
    its spec, and whether every G guarantee held from then on."""
    p5 = solve("G p5").strategy
    assert p5 is not None
    sim = Simulation(GAME, make_policy(policy, GAME, seed, COORDS))
    ex = Executor(p5)
    if not recover:  # what the executor did before: wait for a node to cover the belief
        ex.way_back.states, ex.way_back.seconds = 0, 0.0
    r = sim.reset()
    d = ex.observe(0, r.agent, r.seen)
    assert d is not None
    back, held = None, True
    for k in range(1, 200):
        r = sim.advance()
        if k in (20, 21, 22):
            sim.apply(d.waypoint)
            continue
        d = ex.observe(k, r.agent, r.seen)
        assert d is not None
        if k > 22 and back is None and d.node is not None and not ex.sighting:
            back = k - 23
        if back is not None:
            held = held and d.exact_in_abstract and all(ex.holds(a, d) for a in ex.spec.safety)
        sim.apply(d.waypoint)
    return back, held


@pytest.mark.parametrize("policy", ["evasive", "random"])
def test_a_lost_executor_gets_back_on_a_strategy_whatever_the_target_does(policy: str) -> None:
    """Issue 12: after a fault the executor waited for a strategy node to cover its belief,
    which against the evasive target never happened. Now it solves its way back."""
    before = [_lose_three_steps(policy, seed, recover=False)[0] for seed in range(5)]
    assert before == [None] * 5  # the paper's G p5 strategy: never back on its own
    for seed in range(5):
        back, held = _lose_three_steps(policy, seed, recover=True)
        assert back is not None and back <= 3, (seed, back)
        assert held, seed  # from there on the guarantee holds again, checked every step


def test_kstar_is_proved_by_replay_too() -> None:
    """Issue 13: the least K's counterexample at K*-1, replayed by the simulator's target
    against the strategy at K*, breaks the bound K*-1 within its depth; the strategy
    keeps K* all the while."""
    answer = least_k(GAME, "G p{K}")
    assert answer.k_star is not None and answer.k_star > 1 and answer.proved
    assert answer.at is not None and answer.below is not None
    strategy, cex = answer.at.result.strategy, answer.below.result.counterexample
    assert strategy is not None and cex is not None
    unknowns = replay_against(cex, strategy)
    assert max(unknowns) <= answer.k_star  # the strategy keeps its bound
    assert max(unknowns) > answer.k_star - 1  # and the counterexample breaks the one below


def test_simulate_runs_the_strategy_and_the_baselines_on_the_same_seeds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 13: many seeded runs in process; the strategy never breaks its bound."""
    from surveillance_sim.simulator.campaign import main

    p5 = solve("G p5").strategy
    assert p5 is not None
    path = tmp_path / "p5.json"
    p5.write(path)
    cex = tmp_path / "p2.json"
    cex.write_text(json.dumps(solve("G p2").to_json()))
    args = [str(WORLDS / "paper5x5.yaml"), str(path), "--runs", "8", "--steps", "150"]
    assert main([*args, "--counterexample", str(cex), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["results"]) == {"random", "evasive", "goal", "replay"}
    for by in out["results"].values():
        assert set(by) == {"strategy", "greedy", "random"}
        assert by["strategy"]["G_broke_in_runs"] == {"p5": 0}
        assert by["strategy"]["largest_exact_unknown"] <= 5
        assert all(t["runs"] == 8 and t["steps"] == 8 * 150 for t in by.values())
    # the same seeds give the same table
    assert main([*args, "--counterexample", str(cex), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)

    def strip(results: dict[str, Any]) -> dict[str, Any]:
        return {
            p: {a: {k: v for k, v in t.items() if k != "steps_per_second"} for a, t in by.items()}
            for p, by in results.items()
        }

    assert strip(again["results"]) == strip(out["results"])
    # a strategy for another game is refused in one line
    other = tmp_path / "other.json"
    other.write_text(path.read_text().replace('"initial":4', '"initial":9', 1))
    assert main([str(WORLDS / "paper5x5.yaml"), str(other)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_simulate_on_a_cluster_gives_the_same_tallies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every (policy, agent) campaign a task: on a local cluster and on one started with
    ``dask scheduler`` / ``dask worker``, the seeded tallies are the ones run here."""
    from dask_testlib import dask_cluster

    from surveillance_sim.simulator.campaign import main

    p5 = solve("G p5").strategy
    assert p5 is not None
    path = tmp_path / "p5.json"
    p5.write(path)
    args = [str(WORLDS / "paper5x5.yaml"), str(path), "--runs", "4", "--steps", "60", "--json"]

    def tallies(*how: str) -> dict[str, Any]:
        assert main([*args, *how]) == 0
        results: dict[str, Any] = json.loads(capsys.readouterr().out)["results"]
        for by in results.values():
            for t in by.values():
                t.pop("steps_per_second")
        return results

    here = tallies()
    assert len(here) >= 3 and all(len(by) == 3 for by in here.values())
    assert tallies("--jobs", "2") == here
    with dask_cluster(tmp_path / "dask", workers=2) as cluster:
        assert tallies("--scheduler", cluster.address) == here


def other_world(tmp_path: Path) -> Path:
    """The paper's world with its wall moved left: as many cells, another game."""
    text = (WORLDS / "paper5x5.yaml").read_text().split("partitions:")[0]
    path = tmp_path / "other.yaml"
    path.write_text(text.replace(".###.", "###.."))
    return path


def test_a_counterexample_is_checked_against_the_game_it_is_loaded_for(tmp_path: Path) -> None:
    """Red team: a counterexample names no game; one of another world's game was replayed
    as nonsense. Its plays must be plays of the game it is loaded for."""
    p2 = solve("G p2").to_json()["counterexample"]
    path = tmp_path / "p2.json"
    path.write_text(json.dumps(p2))
    assert load_counterexample(path, GAME).to_json() == p2  # its own game: loaded
    other = load_world(other_world(tmp_path)).to_game()
    assert other.n_agent == GAME.n_agent and other.n_target == GAME.n_target
    ConcreteCounterexample.from_json(p2, other)  # types and ranges alone: no objection
    with pytest.raises(InputError) as info:
        load_counterexample(path, other)
    assert f"{path}: not a counterexample of this game: counterexample.nodes[" in str(info.value)
    root, first = p2["initial"], p2["nodes"][p2["initial"]]
    move, child = next(iter(first["next"].items()))
    far = next(a for a in range(GAME.n_agent) if a not in GAME.agent_moves[first["agent"]])
    cases = {
        "target_initial": ({"target_initial": 0}, "target_initial: 0, but the game's target"),
        "root": ({"root_agent": far}, f"nodes[{root}]: agent {far} with belief"),
        "move": ({"move": far}, f"nodes[{root}].next: {far} is not an agent move from"),
        "belief": ({"belief": [0]}, f"nodes[{child}]: agent {move} with belief [0], but node"),
        "seen": ({"observation": f"seen:{GAME.n_target - 1}"}, "the target cannot make 'seen:"),
    }
    for name, (change, words) in cases.items():
        data = json.loads(json.dumps(p2))
        node = data["nodes"][root]
        if "target_initial" in change:
            data["target_initial"] = change["target_initial"]
        if "root_agent" in change:
            node["agent"] = change["root_agent"]
        if "move" in change:
            node["next"] = {str(change["move"]): child}
        if "belief" in change:
            data["nodes"][child]["belief"] = change["belief"]
        if "observation" in change:
            node["observation"] = change["observation"]
        bad = tmp_path / f"{name}.json"
        bad.write_text(json.dumps(data))
        with pytest.raises(InputError) as info:
            load_counterexample(bad, GAME)
        assert words in str(info.value) and "\n" not in str(info.value), (name, info.value)


def test_simulate_refuses_to_replay_another_worlds_counterexample(tmp_path: Path) -> None:
    world = other_world(tmp_path)
    strategy = synthesize(load_world(world).to_game(), parse_spec("G p5")).strategy
    assert strategy is not None
    strategy.write(tmp_path / "p5.json")
    cex = tmp_path / "p2.json"
    cex.write_text(json.dumps(solve("G p2").to_json()))  # the paper world's
    args = [str(world), str(tmp_path / "p5.json"), "--runs", "1", "--steps", "5"]
    command = [sys.executable, "-m", "surveillance_sim.simulator.campaign", *args]
    done = subprocess.run(
        [*command, "--policy", "replay", "--counterexample", str(cex)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == exit_status.BAD_INPUT, done.stderr
    assert done.stderr.count("\n") == 1 and done.stdout == "", done.stderr
    assert f"simulate: error: {cex}: not a counterexample of this game: " in done.stderr


@pytest.mark.parametrize("forged", ["detection_first", "detection_after", "pose_first"])
@pytest.mark.parametrize("seed", range(3))
def test_pre_empted_forged_evidence_breaks_no_guarantee_the_executor_claims(
    forged: str, seed: int
) -> None:
    """Every step a stranger publishes evidence for it too: a sighting at the agent's own
    cell, before or after the genuine detection, or a pose at the far corner before the
    genuine pose. Each such step is decided on the safe side: the true target stays in
    the exact belief, and whenever the executor is on a strategy node (claiming G p5) the
    belief is inside its abstraction and p5 holds."""
    p5 = solve("G p5").strategy
    assert p5 is not None
    sim = Simulation(GAME, make_policy("evasive", GAME, seed, COORDS))
    ex = Executor(p5)
    ex.way_back.seconds = 0.0
    pairing = StepPairing(ex)
    r = sim.reset()
    pairing.pose(0, r.agent)
    [answer] = pairing.detection(0, r.seen)
    corner = GAME.n_agent - 1
    for k in range(1, 120):
        sim.apply(answer.decision.waypoint)
        r = sim.advance()
        got = []
        if forged == "detection_first":
            got += pairing.detection(k, r.agent)
        if forged == "pose_first":
            got += pairing.pose(k, corner if r.agent != corner else 0)
        got += pairing.pose(k, r.agent) + pairing.detection(k, r.seen)
        if forged == "detection_after":
            got += pairing.detection(k, r.agent)
        assert got, k
        answer = got[-1]
        d = answer.decision
        assert d.step == k and d.exact >> r.target & 1, (k, d)
        if d.node is not None and "conflicting_evidence" not in d.faults:
            assert d.exact_in_abstract and ex.unknown(d) <= 5
    conflicted = pairing.counts["conflicting_detection"] + pairing.counts["conflicting_pose"]
    assert conflicted >= 100


def test_simulate_skips_the_goal_policy_without_a_goal_and_takes_row_col_cells(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 19: on an imported map the top-left cell is often a wall, and the goal policy
    made simulate fail; --goal-cells took internal cell numbers."""
    from surveillance_sim.simulator.campaign import main

    text = (WORLDS / "paper5x5.yaml").read_text().split("partitions:")[0]
    walled = tmp_path / "walled.yaml"
    walled.write_text(text.replace("....A\n", "#...A\n", 1))
    game = load_world(walled).to_game()
    result = synthesize(game, parse_spec("G p5"))
    assert result.strategy is not None
    path = tmp_path / "s.json"
    result.strategy.write(path)
    base = [str(walled), str(path), "--runs", "2", "--steps", "20", "--json", "--no-baselines"]
    assert main(base) == 0
    captured = capsys.readouterr()
    assert set(json.loads(captured.out)["results"]) == {"random", "evasive"}
    assert "goal policy skipped" in captured.err and captured.err.count("\n") == 1
    assert main([*base, "--policy", "goal", "--goal-cells", "4,0", "1,2"]) == 0
    assert set(json.loads(capsys.readouterr().out)["results"]) == {"goal"}
    for bad, needle in (("0,0", "0,0 is not a free cell"), ("2,2", "2,2 is not a free cell")):
        assert main([*base, "--policy", "goal", "--goal-cells", bad]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1, err
    with pytest.raises(SystemExit) as exc:  # argparse's own answer: one line, status 2
        main([*base, "--goal-cells", "x"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "expected ROW,COL" in err and err.count("\n") == 1, err
