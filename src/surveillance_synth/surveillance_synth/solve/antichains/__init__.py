"""The belief-set game solved on downward-closed families of beliefs (Sections II-B, V).

The belief-set game is monotone in the belief, so every set of the GR(1) fixpoint is, at
each agent location, downward closed and kept as its antichain, the maximal beliefs
(Doyen and Raskin's antichains for games of imperfect information). The rooms:

- :mod:`~surveillance_synth.solve.antichains.families`: the families, their union and
  meet, ``pre∀`` and the closed form of the controllable predecessor;
- :mod:`~surveillance_synth.solve.antichains.fixpoint`: the GR(1) fixpoint on families;
- :mod:`~surveillance_synth.solve.antichains.proofs`: the agent's strategy read off the
  fixpoint's layers, the target's counterexample off its iterations.
- :mod:`~surveillance_synth.solve.antichains.rows`: the quadratic loops (subset tests,
  ``pre∀``) on rows of words through numba kernels, with the pure-Python loops' results.

A spec whose ``p_K`` atoms meet large beliefs in too many ways (``G p10`` over a belief
of fifty hidden locations has C(50, 10) maximal subsets) is not for this engine:
:class:`~surveillance_synth.errors.Unsuited` says so, and the caller solves the explicit
game instead.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from surveillance_synth.errors import Unsuited
from surveillance_synth.model.game import SurveillanceGame
from surveillance_synth.model.spec import Spec
from surveillance_synth.refinement.concrete_counterexample import ConcreteCounterexample
from surveillance_synth.solve.antichains.fixpoint import AntichainSolver, Solution
from surveillance_synth.solve.antichains.proofs import (
    NotWinning,
    counterexample_from,
    strategy_from,
)
from surveillance_synth.solve.strategy import Strategy

__all__ = ["Solution", "prove", "solve_by_antichains", "within_seconds"]


def within_seconds(check: Callable[[], None], seconds: float | None) -> Callable[[], None]:
    """``check``, and :class:`Unsuited` once ``seconds`` have passed (None: never)."""
    if seconds is None:
        return check
    deadline = time.perf_counter() + seconds

    def checked() -> None:
        check()
        if time.perf_counter() > deadline:
            raise Unsuited(f"no answer within its {seconds:.3g} s")

    return checked


def solve_by_antichains(
    game: SurveillanceGame,
    spec: Spec,
    check: Callable[[], None],
    seconds: float | None = None,
    progress: Callable[[int], None] | None = None,
    *,
    compiled: bool | None = None,
) -> tuple[Solution, Strategy | ConcreteCounterexample | None]:
    """Decide ``spec`` on the belief-set game by antichains, with its proof.

    The proof is the agent's strategy when realizable, the target's counterexample when
    not and the spec has no assumptions (:func:`counterexample_from`), else None.
    Raises :class:`Unsuited` when a family grows past :data:`~.families.MAX_ELEMENTS` maximal
    beliefs or the solve takes more than ``seconds`` (the caller then solves the
    explicit game), and whatever ``check`` raises. ``progress`` is told the engine's
    work now and then (:meth:`~.families.BeliefFamilies.done`). ``compiled``: the
    compiled loops (None: when numba is installed; the answer is the same either way).
    """
    solver = AntichainSolver(
        game, spec, within_seconds(check, seconds), progress, compiled=compiled
    )
    return prove(solver)


def prove(solver: AntichainSolver) -> tuple[Solution, Strategy | ConcreteCounterexample | None]:
    """``solver``'s fixpoint (Section V) and its proof, as :func:`solve_by_antichains`.

    Each iteration of ``νZ`` is asked for a strategy that stays in it, which ends the
    solve early where one does (:meth:`AntichainSolver.solve`'s ``certify``).
    """
    won: list[Strategy] = []

    def certify(candidate: Solution) -> bool:
        try:
            won.append(strategy_from(candidate, solver))
        except NotWinning:
            return False
        return True

    solution = solver.solve(certify=certify)
    if solution.realizable:
        return solution, won[0] if won else strategy_from(solution, solver)
    if solver.spec.assumptions:
        return solution, None
    return solution, counterexample_from(solution, solver)
