"""The belief-set game solved on antichains (solve/antichains/) against the explicit one.

Every answer of the antichain engine is compared with the explicit game's (the CEGAR
loop without it) on seeded random grids and graphs, and every strategy it writes is
checked by the independent ``verify``. The paper's 5x5 game gives its known answers.
The engine steps aside where it should (an unsuited spec, an unrealizable one) and
stops inside its phase on a time limit.
"""

from __future__ import annotations

import copy
import random
import threading

import pytest

from surveillance_synth.check.verify import verify_counterexample, verify_strategy
from surveillance_synth.errors import Unsuited
from surveillance_synth.model.belief import UNSEEN, BeliefModel
from surveillance_synth.model.game import SurveillanceGame, load_game
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement import antichain_race
from surveillance_synth.refinement.budget import Status
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.refinement.loop import RoundLimitError, synthesize
from surveillance_synth.solve.antichains import families, solve_by_antichains
from surveillance_synth.solve.antichains.families import covers, maximal, merge
from surveillance_synth.solve.antichains.fixpoint import AntichainSolver, Solution
from surveillance_synth.solve.antichains.proofs import (
    NotWinning,
    counterexample_from,
    strategy_from,
)
from surveillance_synth.solve.strategy import Strategy
from synth_testlib import PAPER5X5, random_graph_game, random_grid_game, random_spec


def test_maximal_and_merge_keep_exactly_the_maximal_sets() -> None:
    rng = random.Random(7)
    for _ in range(300):
        sets = [rng.randrange(1, 64) for _ in range(rng.randint(0, 12))]
        kept = maximal(sets)
        assert set(kept) == {b for b in sets if not any(b != c and b & ~c == 0 for c in sets)}
        more = [rng.randrange(1, 64) for _ in range(rng.randint(0, 6))]
        assert merge(kept, more) == maximal([*sets, *more])
        for b in range(1, 64):
            assert covers(kept, b) == any(b & ~c == 0 for c in sets)


@pytest.mark.parametrize("seed", range(240))
def test_antichains_agree_with_the_explicit_game(seed: int) -> None:
    """Same realizability as the explicit game; every strategy passes ``verify``."""
    rng = random.Random(f"antichains-{seed}")
    game = random_grid_game(rng, sides=(2, 5)) if seed % 2 else random_graph_game(rng)
    spec = parse_spec(random_spec(rng))
    explicit = synthesize(game, spec, antichains=False)
    solution, proof = solve_by_antichains(game, spec, lambda: None)
    assert solution.realizable == explicit.realizable, (seed, spec.text)
    if solution.realizable:
        assert isinstance(proof, Strategy)
        verdict = verify_strategy(game, proof, spec)
        assert verdict.ok, (seed, spec.text, verdict.message)
        assert proof.partition.to_lists() == [[t] for t in range(game.n_target)]
    elif spec.assumptions:
        assert proof is None
    else:  # the target's strategy read off the fixpoint's levels
        assert isinstance(proof, ConcreteCounterexample)
        verdict = verify_counterexample(game, spec, proof)
        assert verdict.ok, (seed, spec.text, verdict.message)


@pytest.fixture
def antichains_first(monkeypatch: pytest.MonkeyPatch) -> None:
    """The antichains' turn after the first round, as long as they need.

    Refinement's head start is 0 and a unit of its work buys the antichains a billion.
    """
    monkeypatch.setattr(antichain_race, "HEAD_START", 0)
    monkeypatch.setattr(antichain_race, "ANTICHAIN_RATE", 1e9)


def test_what_refinement_answers_at_once_stays_its_answer() -> None:
    game, spec = load_game(PAPER5X5), parse_spec("GF p2")
    result = synthesize(game, spec)
    assert result.path in {"refinement", "exact"} and result.realizable
    assert result.iterations > 0 and len(result.partition) < game.n_target


@pytest.mark.parametrize(("text", "realizable"), [("GF p2", True), ("G p5 & GF p1", True)])
@pytest.mark.usefixtures("antichains_first")
def test_the_paper_game_by_antichains(text: str, realizable: bool) -> None:
    game, spec = load_game(PAPER5X5), parse_spec(text)
    result = synthesize(game, spec)
    assert result.path == "antichains"
    assert result.realizable is realizable
    assert result.rounds[-1].seconds["antichains"] > 0
    assert result.strategy is not None
    assert verify_strategy(game, result.strategy, spec).ok
    assert result.to_json()["partition_size"] == game.n_target


@pytest.mark.usefixtures("antichains_first")
def test_an_unrealizable_spec_gets_the_target_strategy_of_the_fixpoint() -> None:
    """`G p2 & GF p1` on the paper's game: antichains say no and show why."""
    game, spec = load_game(PAPER5X5), parse_spec("G p2 & GF p1")
    result = synthesize(game, spec)
    assert not result.realizable and result.path == "antichains"
    assert result.counterexample is not None
    assert verify_counterexample(game, spec, result.counterexample).ok


@pytest.mark.usefixtures("antichains_first")
def test_with_assumptions_the_rounds_find_the_counterexample() -> None:
    """Antichains read no counterexample of a spec with assumptions: the rounds do."""
    game = load_game(PAPER5X5)
    game.target_labels["near"] = game.all_targets  # the target is always near
    spec = parse_spec("GF near -> G p2 & GF p1")
    solution, proof = solve_by_antichains(game, spec, lambda: None)
    assert not solution.realizable and proof is None
    result = synthesize(game, spec)
    assert not result.realizable and result.path != "antichains"
    assert result.counterexample is not None
    assert verify_counterexample(game, spec, result.counterexample).ok


@pytest.mark.parametrize("seed", range(60))
def test_counterexamples_of_liveness_are_verified(seed: int) -> None:
    """Unrealizable ``GF`` specs without assumptions: the fixpoint's target strategy wins."""
    rng = random.Random(f"liveness-{seed}")
    game = random_grid_game(rng, sides=(3, 6)) if seed % 2 else random_graph_game(rng)
    spec = parse_spec(rng.choice(["GF p1", "GF p2", "G p4 & GF p1", "GF p1 & G p3"]))
    explicit = synthesize(game, spec, antichains=False)
    solution, proof = solve_by_antichains(game, spec, lambda: None)
    assert solution.realizable == explicit.realizable, (seed, spec.text)
    if not solution.realizable:
        assert isinstance(proof, ConcreteCounterexample)
        verdict = verify_counterexample(game, spec, proof)
        assert verdict.ok, (seed, spec.text, verdict.message)


def test_the_fixpoint_stops_once_the_initial_state_is_lost() -> None:
    """Unrealizable: the iterations of ``νZ`` stop at the first without the initial state.

    They are the first ones of the whole fixpoint's, whose ``Z`` is within the last one
    kept; the counterexample read off them wins. Seeded games where the whole fixpoint
    goes on after the initial state is lost (it does on most) show the stop.
    """
    stopped = 0
    for seed in range(40):
        rng = random.Random(f"stop-{seed}")
        game = random_grid_game(rng, sides=(3, 6)) if seed % 2 else random_graph_game(rng)
        spec = parse_spec(rng.choice(["GF p1", "GF p2", "G p4 & GF p1", "GF p1 & GF goal"]))
        if "goal" in spec.text and "goal" not in game.agent_labels:
            spec = parse_spec("GF p1")
        early = AntichainSolver(game, spec, lambda: None).solve()
        whole = AntichainSolver(game, spec, lambda: None).solve(whole=True)
        assert early.realizable == whole.realizable, (seed, spec.text)
        if whole.realizable:
            assert early.levels == whole.levels and early.z == whole.z
            continue
        n = len(early.levels)
        assert early.levels == whole.levels[:n], (seed, spec.text)
        a0, t0 = game.agent_initial, 1 << game.target_initial
        assert all(covers(z[a0], t0) for z, _ in early.levels)
        assert n == len(whole.levels) or not covers(whole.levels[n][0][a0], t0)
        assert all(covers(e, m) for w, e in zip(whole.z, early.z, strict=True) for m in w)
        stopped += n < len(whole.levels)
        if not spec.assumptions:
            solver = AntichainSolver(game, spec, lambda: None)
            cex = counterexample_from(solver.solve(), solver)
            assert verify_counterexample(game, spec, cex).ok, (seed, spec.text)
    assert stopped >= 3, stopped


def test_an_iteration_a_strategy_stays_in_is_won_before_the_fixpoint() -> None:
    """Realizable: an iteration of ``νZ`` whose strategy stays in it ends the solve early.

    The strategy read off it (goals moving into it, the ranks of the iteration before)
    passes ``verify``; where it does not stay, ``strategy_from`` says so (NotWinning)
    and the iterations go on. Seeded games where that happens before the fixpoint show
    the early end.
    """
    early_ends = refused = 0
    for seed in range(60):
        rng = random.Random(f"certify-{seed}")
        game = random_grid_game(rng, sides=(3, 6)) if seed % 2 else random_graph_game(rng)
        spec = parse_spec(rng.choice(["GF p1", "GF p2", "G p4 & GF p1", "GF p1 & GF p2"]))
        solver = AntichainSolver(game, spec, lambda: None)
        won: list[Strategy] = []

        def certify(
            candidate: Solution, solver: AntichainSolver = solver, won: list[Strategy] = won
        ) -> bool:
            nonlocal refused
            try:
                won.append(strategy_from(candidate, solver))
            except NotWinning:
                refused += 1
                return False
            return True

        early = solver.solve(certify=certify)
        whole = AntichainSolver(game, spec, lambda: None).solve(whole=True)
        assert early.realizable == whole.realizable, (seed, spec.text)
        if won:
            assert early.realizable and len(early.levels) < len(whole.levels)
            verdict = verify_strategy(game, won[0], spec)
            assert verdict.ok, (seed, spec.text, verdict.message)
            early_ends += 1
    assert early_ends >= 3 and refused >= 3, (early_ends, refused)


def _true_after(game: SurveillanceGame, cex: ConcreteCounterexample, k: int) -> int:
    """The belief after node ``k``'s observation, from its belief (Section II-B)."""
    reach = 0
    for t in range(game.n_target):
        if cex.beliefs[k] >> t & 1:
            reach |= sum(1 << u for u in game.target_moves[t])
    obs = cex.observations[k]
    return reach & ~game.visible[cex.agents[k]] if obs is None else 1 << obs


def test_a_counterexample_commits_the_target_to_a_part_of_the_belief(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The target of the fixpoint's counterexample commits to a least losing part of each
    belief: fewer nodes than with the whole beliefs, each node's belief within the true
    one, the graph a target win; and a part that does not lose is refused."""
    from surveillance_synth.solve.antichains import proofs

    cut = part = 0
    for seed in range(60):
        rng = random.Random(f"liveness-{seed}")
        game = random_grid_game(rng, sides=(3, 6)) if seed % 2 else random_graph_game(rng)
        spec = parse_spec(rng.choice(["GF p1", "GF p2", "G p4 & GF p1", "GF p1 & G p3"]))
        _, proof = solve_by_antichains(game, spec, lambda: None)
        if not isinstance(proof, ConcreteCounterexample):
            continue
        with monkeypatch.context() as whole:  # the whole beliefs, as before the cut
            whole.setattr(proofs, "_least_outside", lambda index, family, belief, prefer: belief)
            _, uncut = solve_by_antichains(game, spec, lambda: None)
        assert isinstance(uncut, ConcreteCounterexample)
        assert verify_counterexample(game, spec, uncut).ok
        assert len(proof) <= len(uncut), seed
        cut += len(proof) < len(uncut)
        for k in range(len(proof)):
            if not proof.violates[k]:
                after = _true_after(game, proof, k)
                for m in proof.next[k].values():
                    assert proof.beliefs[m] and not proof.beliefs[m] & ~after, (seed, k, m)
                    part += proof.beliefs[m] != after
        # a leaf's belief cut to one cell no longer violates G pK (K >= 1): refused
        leaves = [k for k in range(len(proof)) if proof.violates[k]]
        if leaves and spec.safety:
            forged = copy.deepcopy(proof)
            forged.beliefs[leaves[0]] &= -forged.beliefs[leaves[0]]
            assert not verify_counterexample(game, spec, forged).ok, seed
        # nor does the graph refute a spec every play meets
        assert not verify_counterexample(game, parse_spec(f"G p{game.n_target}"), proof).ok
    assert cut and part  # the cut was made, and it made graphs smaller


def test_a_counterexample_reuses_its_nodes_where_a_least_part_will_do(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Of the least losing parts, one already in the graph is taken: graphs are no larger
    in all than with the first part, smaller on some, and each is a target win."""
    from surveillance_synth.solve.antichains import proofs

    reused = first = 0
    for seed in range(60):
        rng = random.Random(f"reuse-{seed}")
        game = random_grid_game(rng, sides=(4, 7)) if seed % 2 else random_graph_game(rng)
        spec = parse_spec(rng.choice(["GF p1", "GF p2", "G p5 & GF p1"]))
        _, proof = solve_by_antichains(game, spec, lambda: None)
        if not isinstance(proof, ConcreteCounterexample):
            continue
        with monkeypatch.context() as plain:  # the first part of the least size
            plain.setattr(proofs, "_preferred_part", lambda *args: 0)
            _, plainly = solve_by_antichains(game, spec, lambda: None)
        assert isinstance(plainly, ConcreteCounterexample)
        for cex in (proof, plainly):
            assert verify_counterexample(game, spec, cex).ok, seed
        reused += len(proof)
        first += len(plainly)
    assert 0 < reused < first, (reused, first)


def test_an_empty_belief_is_no_counterexample() -> None:
    game, spec = load_game(PAPER5X5), parse_spec("G p2 & GF p1")
    _, proof = solve_by_antichains(game, spec, lambda: None)
    assert isinstance(proof, ConcreteCounterexample)
    forged = copy.deepcopy(proof)
    forged.beliefs[forged.next[forged.initial][next(iter(forged.next[forged.initial]))]] = 0
    verdict = verify_counterexample(game, spec, forged)
    assert not verdict.ok and verdict.kind == "belief", verdict


@pytest.mark.usefixtures("antichains_first")
def test_an_unsuited_instance_is_solved_by_the_explicit_games(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Too many maximal beliefs: the engine steps aside and the rounds answer."""
    game, spec = load_game(PAPER5X5), parse_spec("GF p2")
    monkeypatch.setattr(families, "MAX_ELEMENTS", 2)
    with pytest.raises(Unsuited):
        solve_by_antichains(game, spec, lambda: None)
    result = synthesize(game, spec)
    assert result.realizable and result.path != "antichains"
    assert result.strategy is not None and verify_strategy(game, result.strategy, spec).ok


def test_the_engine_steps_aside_after_its_share_of_the_time() -> None:
    game, spec = load_game(PAPER5X5), parse_spec("GF p1")
    with pytest.raises(Unsuited, match="no answer within its 0 s"):
        solve_by_antichains(game, spec, lambda: None, seconds=0.0)


@pytest.mark.usefixtures("antichains_first")
def test_a_time_limit_stops_the_engine_inside_its_phase() -> None:
    """The limit is checked inside the antichains' turn, and the message says so."""
    game, spec = load_game(PAPER5X5), parse_spec("GF p1")

    def time_flies_in_the_antichains(status: Status) -> None:
        if status.path == "antichains":
            status.started -= 3600.0  # as if the hour were spent there

    with pytest.raises(RoundLimitError) as stopped:
        synthesize(game, spec, time_limit=60.0, observer=time_flies_in_the_antichains)
    assert "the belief-set game's antichains" in str(stopped.value)
    assert stopped.value.stats["realizable"] is None
    assert (stopped.value.stats["path"], stopped.value.stats["phase"]) == ("antichains",) * 2


@pytest.mark.usefixtures("antichains_first")
def test_the_race_is_deterministic_and_leaves_no_thread() -> None:
    """Turns are counted in work: the same input gives the same answer and strategy."""
    game, spec = load_game(PAPER5X5), parse_spec("GF p1")
    before = threading.active_count()
    first, second = synthesize(game, spec), synthesize(game, spec)
    assert first.path == second.path == "antichains"
    assert first.strategy is not None and second.strategy is not None
    assert first.strategy.to_json() == second.strategy.to_json()
    assert threading.active_count() == before


def test_when_the_rounds_answer_first_the_engine_stops() -> None:
    """A quick refinement answer cancels the engine's thread, which unwinds."""
    game, spec = load_game(PAPER5X5), parse_spec("GF p2")
    before = threading.active_count()
    result = synthesize(game, spec)
    assert result.path == "refinement"
    assert threading.active_count() == before


def test_gf_p1_won_with_no_singleton_belief_after_the_start() -> None:
    """``GF p1`` is not "a singleton belief infinitely often" (issue 30, part 5).

    Three hiding places, the target moving among all three, the agent seeing one at a
    time: the target is never forced into sight and every belief after the start has two
    places, yet the agent keeps one of them in sight, so ``p1`` holds at every step. A
    decomposition of ``GF p1`` through singleton beliefs would call it unrealizable; the
    engines win it, with strategies ``verify`` accepts.
    """
    places = (0, 1, 2)
    game = SurveillanceGame(
        name="three hiding places",
        agent_initial=0,
        target_initial=0,
        agent_moves=((1, 2), (0, 2), (0, 1)),
        target_moves=(places, places, places),
        visible=(0b001, 0b010, 0b100),
        agent_labels={"goal": frozenset({1})},
    )
    model = BeliefModel(game)
    seen, todo = set(), [(0, 1)]
    while todo:  # the belief states the target reaches staying out of sight
        a, belief = todo.pop()
        if (a, belief) not in seen:
            seen.add((a, belief))
            hidden = [after for obs, after in model.observations(a, belief) if obs == UNSEEN]
            assert hidden, (a, belief)  # the target can always stay out of sight
            todo += [(a2, hidden[0]) for a2 in game.agent_moves[a]]
    assert {belief.bit_count() for _, belief in seen - {(0, 1)}} == {2}
    for text in ("GF p1", "G p1", "GF p1 & GF goal"):
        spec = parse_spec(text)
        explicit = synthesize(game, spec, antichains=False)
        solution, proof = solve_by_antichains(game, spec, lambda: None)
        assert explicit.realizable and solution.realizable, text
        for strategy in (explicit.strategy, proof):
            assert isinstance(strategy, Strategy)
            assert verify_strategy(game, strategy, spec).ok, text
