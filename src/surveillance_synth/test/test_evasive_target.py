"""The evasive target's lower bound on K* (check/evasive_target.py) against exact answers.

Every bound must be proved: its counterexample at ``bound - 1`` is checked by ``verify``'s
code, the exact belief game (the singleton partition, no abstraction) agrees that ``G
p(bound-1)`` is unrealizable, and the bound never exceeds the exact K* of the direct
oracle of ``test_misses.py`` (which builds no game of the solver's) or of ``least_k``.
"""

from __future__ import annotations

import importlib
import json
import random
from pathlib import Path

import pytest

from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.check import kstar
from surveillance_synth.check.evasive_target import (
    evasive_counterexample,
    evasive_result,
    explore,
)
from surveillance_synth.check.kstar import least_k
from surveillance_synth.check.verify import Verdict, verify_counterexample
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from synth_testlib import random_graph_game, random_grid_game, run_cli

WORLDS = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds"
#: The direct oracle of test_misses.py and its worlds (a test module beside this one, not
#: a dependency of the package: loaded by name).
MISSES = importlib.import_module("test_misses")


def proved_bound(game: SurveillanceGame) -> int:
    """The evasive bound, its counterexample verified and the exact game agreeing."""
    evasion = explore(game)
    assert evasion.limit is None
    if evasion.bound < 2:
        return evasion.bound
    spec = parse_spec(f"G p{evasion.bound - 1}")
    cex = evasive_counterexample(game, evasion)
    verdict = verify_counterexample(game, spec, cex)
    assert verdict.ok, verdict.message
    exact = synthesize(game, spec, Partition.singletons(game.n_target), exact_budget=None)
    assert not exact.realizable
    return evasion.bound


@pytest.mark.parametrize("m", [0, 1])
@pytest.mark.parametrize("name", sorted(MISSES.WORLD_CASES))
def test_the_bound_is_proved_and_at_most_the_oracles_k_star(name: str, m: int) -> None:
    world = MISSES.with_misses(MISSES.WORLD_CASES[name], m)
    expected = MISSES.Oracle(world, m).k_star()
    bound = proved_bound(world.to_game())
    assert expected is not None and bound <= expected, (name, m, bound, expected)


@pytest.mark.parametrize("name", ["paper5x5.yaml", "case1.yaml", "case2.yaml"])
def test_the_bound_on_the_papers_worlds_is_proved_and_kstar_agrees(name: str) -> None:
    game = load_world(WORLDS / name).to_game()
    bound = proved_bound(game)
    answer = least_k(game, "G p{K}")
    assert answer.proved and answer.k_star is not None
    assert bound <= answer.k_star
    if name == "paper5x5.yaml":  # Section V: G p2 unrealizable, G p3 realizable
        assert (bound, answer.k_star) == (3, 3)


@pytest.mark.parametrize("seed", range(40))
def test_on_random_games_the_bound_is_proved_and_below_k_star(seed: int) -> None:
    rng = random.Random(seed)
    game = random_grid_game(rng) if seed % 2 else random_graph_game(rng)
    bound = proved_bound(game)
    answer = least_k(game, "G p{K}")
    assert answer.proved
    if answer.k_star is not None:
        assert bound <= answer.k_star


def test_kstar_records_the_evasive_check_and_its_proof() -> None:
    game = load_world(WORLDS / "paper5x5.yaml").to_game()
    out = least_k(game, "G p{K}").to_json()
    below = out["counterexample"]
    assert (out["k_star"], below["k"], below["verified"]) == (3, 2, True)
    assert [c["k"] for c in out["checks"]] == [2, 3]  # the bound's proof, then its probe
    assert json.loads(json.dumps(out)) == out


def test_a_bound_whose_counterexample_fails_its_check_is_not_used(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    game = load_world(WORLDS / "paper5x5.yaml").to_game()

    def refuse(*_: object) -> Verdict:
        return Verdict(False, "leaf", "refused by the test")

    monkeypatch.setattr(kstar, "verify_counterexample", refuse)
    done: dict[int, kstar.Check] = {}
    assert kstar._evasive_lower(game, "G p{K}", done, None, None) == 1
    assert not done


def test_a_changed_node_makes_the_counterexample_fail_its_check() -> None:
    game = load_world(WORLDS / "paper5x5.yaml").to_game()
    evasion = explore(game)
    spec = parse_spec(f"G p{evasion.bound - 1}")
    cex = evasive_counterexample(game, evasion)
    leaf = cex.violates.index(True)
    cex.beliefs[leaf] = 1 << game.target_initial  # a belief the play cannot reach there
    assert not verify_counterexample(game, spec, cex).ok


@pytest.mark.parametrize("form", ["GF p{K}", "GF p{K} & GF goal"])
def test_a_form_without_a_safety_p_k_gets_no_evasive_bound(form: str) -> None:
    game = load_world(WORLDS / "paper5x5.yaml").to_game()
    done: dict[int, kstar.Check] = {}
    assert kstar._evasive_lower(game, form, done, None, None) == 1
    assert not done


def test_a_budget_stops_the_search_with_the_bound_so_far() -> None:
    game = load_world(WORLDS / "team_rooms.yaml").to_game()
    calls = []

    def check(states: int) -> None:
        calls.append(states)
        if len(calls) > 3:
            raise kstar.RoundLimitError("stopped by the test")

    evasion = explore(game, check=check)
    assert evasion.limit == "stopped by the test"
    whole = explore(game)
    assert evasion.bound <= whole.bound and len(evasion.graph) < len(whole.graph)
    if evasion.bound >= 2:
        cex = evasive_counterexample(game, evasion)
        assert verify_counterexample(game, parse_spec(f"G p{evasion.bound - 1}"), cex).ok


def test_a_limit_on_a_large_world_names_regions_and_on_a_small_one_not(tmp_path: Path) -> None:
    rows = ["." * 12] * 11 + ["." * 11 + "T"]
    world = tmp_path / "open.yaml"
    world.write_text(
        "format: surveillance-world/1\nname: open\nmap: |\n"
        + "".join(f"  {'A' + r[1:] if i == 0 else r}\n" for i, r in enumerate(rows))
        + "sensor: {range: 2.5}\n"
    )
    for path, hinted in ((world, True), (WORLDS / "paper5x5.yaml", False)):
        proc = run_cli("kstar", path, "--max-states", "5")
        assert proc.returncode == 3, proc.stderr
        line = proc.stderr.strip().splitlines()[-1]
        assert "outgrew --max-states 5" in line
        assert (f"`regions {path} --count 2 --kstar`" in line) == hinted, line
        assert ("144 cells" in line) == hinted


def test_a_proof_too_large_gives_the_largest_bound_whose_proof_is_small() -> None:
    game = load_world(WORLDS / "team_rooms.yaml").to_game()
    evasion = explore(game)
    whole = len(evasive_counterexample(game, evasion))
    bound, result = evasive_result(game, evasion, max_nodes=whole - 1)
    assert result.counterexample is not None
    assert bound < evasion.bound and len(result.counterexample) <= whole - 1
    if bound >= 2:
        spec = parse_spec(f"G p{bound - 1}")
        assert verify_counterexample(game, spec, result.counterexample).ok
    same, full = evasive_result(game, evasion)
    assert same == evasion.bound and full.counterexample is not None
    assert len(full.counterexample) == whole


def test_kstar_on_a_cluster_starts_from_the_evasive_bound_too() -> None:
    """``least_k_on`` (kstar's checks as tasks) gets the same proved lower end first: the
    paper's world is settled by the bound's proof and one round, as ``least_k``."""
    from surveillance_synth.check.cluster import connected
    from surveillance_synth.check.kstar import n_cells
    from surveillance_synth.check.parallel_kstar import least_k_on, spread

    game = load_world(WORLDS / "paper5x5.yaml").to_game()
    with connected(2) as cluster:
        out = least_k_on(cluster, game, "G p{K}").to_json()
    below = out["counterexample"]
    assert (out["k_star"], below["k"], below["verified"]) == (3, 2, True)
    # the bound's proof (2), then one round: its probe (3) beside the k-ary split of
    # [3, top] on two workers and the top; without the bound, rounds from [1, top]
    top = n_cells(game)
    assert [c["k"] for c in out["checks"]] == [2, 3, *spread(3, top, 1), top]
