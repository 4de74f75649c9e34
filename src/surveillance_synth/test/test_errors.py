"""One exception root: every exception class of the core sits beneath exactly one tier."""

import importlib
import inspect
import pkgutil

import pytest

import surveillance_synth
from surveillance_synth import InputError, LimitReached, SurveillanceError, Unsuited
from surveillance_synth.model.game import load_game
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.refinement.loop import synthesize
from surveillance_synth.solve.antichains import solve_by_antichains
from synth_testlib import PAPER5X5

TIERS = (InputError, LimitReached, Unsuited)

#: The tier of each exception the issue names, and the built-in base it kept.
EXPECTED = {
    "InputError": (InputError, ValueError),
    "GameError": (InputError, ValueError),
    "SpecError": (InputError, ValueError),
    "PartitionError": (InputError, ValueError),
    "StrategyError": (InputError, ValueError),
    "MapError": (InputError, ValueError),
    "WorldError": (InputError, ValueError),
    "MavlinkConnectionError": (InputError, ValueError),
    "RoundLimitError": (LimitReached, RuntimeError),
    "GameTooLargeError": (LimitReached, RuntimeError),
    "BudgetSpent": (LimitReached, Exception),
    "Unsuited": (Unsuited, Exception),
}


def core_exceptions() -> dict[str, type[BaseException]]:
    """Every public exception class defined in the core (the ROS 2 nodes aside)."""
    found: dict[str, type[BaseException]] = {}
    for info in pkgutil.walk_packages(surveillance_synth.__path__, "surveillance_synth."):
        if info.name.startswith("surveillance_synth.nodes") or info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if (
                inspect.isclass(value)
                and issubclass(value, BaseException)
                and value.__module__ == info.name
                and not name.startswith("_")
            ):
                found[name] = value
    return found


def test_every_exception_of_the_core_is_beneath_exactly_one_tier() -> None:
    found = core_exceptions()
    assert set(EXPECTED) <= set(found), set(EXPECTED) - set(found)
    for name, cls in found.items():
        if cls is SurveillanceError or cls in TIERS:
            continue
        assert issubclass(cls, SurveillanceError), name
        assert sum(issubclass(cls, tier) for tier in TIERS) == 1, name


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_named_exception_is_beneath_its_tier_and_keeps_its_base(name: str) -> None:
    cls = core_exceptions()[name]
    tier, builtin = EXPECTED[name]
    assert issubclass(cls, tier)
    assert issubclass(cls, SurveillanceError)
    assert issubclass(cls, builtin)  # an `except ValueError` written before still catches it


def test_the_tiers_are_disjoint_beneath_the_root() -> None:
    for tier in TIERS:
        assert issubclass(tier, SurveillanceError)
        assert [other for other in TIERS if issubclass(tier, other)] == [tier]


def test_raised_errors_are_caught_by_their_tier() -> None:
    game = load_game(PAPER5X5)
    with pytest.raises(InputError):
        parse_spec("G p5 &")
    with pytest.raises(LimitReached) as limit:
        synthesize(game, parse_spec("G p5"), max_rounds=0, antichains=False, exact_budget=None)
    assert limit.value.stats["realizable"] is None  # type: ignore[attr-defined]
    with pytest.raises(Unsuited):
        solve_by_antichains(game, parse_spec("GF p1"), lambda: None, seconds=0.0)
