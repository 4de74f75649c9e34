"""Surveillance strategy synthesis via belief abstraction (Bharadwaj, Dimitrova, Topcu).

What a script needs, in the order of the paper's pipeline: load a world or a game
(Section II-A), parse a spec (II-C), synthesize a strategy or a counterexample by
abstraction refinement (III-V), check the answer independently on the exact belief-set
game (II-B), and run the strategy on evidence. Each name is imported from its module
when first used, so ``import surveillance_synth`` costs nothing.

>>> from importlib.resources import files
>>> import surveillance_synth as ss
>>> world = ss.load_world(files("surveillance_synth") / "worlds" / "paper5x5.yaml")
>>> game, spec = world.to_game(), ss.parse_spec("G p5")
>>> result = ss.synthesize(game, spec)
>>> result.realizable, ss.verify_strategy(game, result.strategy, spec).ok
(True, True)
>>> executor = ss.Executor(result.strategy)
>>> first = executor.observe(0, game.agent_initial, None)  # step 0: the initial state
>>> first.node, first.exact == 1 << game.target_initial
(0, True)
>>> ss.synthesize(game, ss.parse_spec("G p2")).counterexample is not None
True

Every exception the core raises on purpose is a :class:`SurveillanceError`: an
:class:`InputError` (bad input, one line), :class:`LimitReached` (rounds, time, states or
memory used up) or :class:`Unsuited` (an instance not for an engine).

The core imports without rclpy; the ROS 2 nodes live in :mod:`surveillance_synth.nodes`
and are thin adapters. The command line is :mod:`surveillance_synth.cli` (CONTRACT §5).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Each public name and the module it lives in.
_EXPORTS = {
    "SurveillanceError": "surveillance_synth.errors",
    "InputError": "surveillance_synth.formats.errors",
    "LimitReached": "surveillance_synth.errors",
    "Unsuited": "surveillance_synth.errors",
    "load_world": "surveillance_synth.formats.world_file",
    "World": "surveillance_synth.formats.world",
    "import_map": "surveillance_synth.formats.nav2_map",
    "load_game": "surveillance_synth.model.game",
    "SurveillanceGame": "surveillance_synth.model.game",
    "parse_spec": "surveillance_synth.model.spec",
    "Spec": "surveillance_synth.model.spec",
    "Partition": "surveillance_synth.abstraction.partition",
    "synthesize": "surveillance_synth.refinement.loop",
    "Result": "surveillance_synth.refinement.loop",
    "ConcreteCounterexample": "surveillance_synth.refinement.concrete_counterexample",
    "load_counterexample": "surveillance_synth.refinement.concrete_counterexample",
    "Strategy": "surveillance_synth.solve.strategy",
    "load_strategy": "surveillance_synth.solve.strategy",
    "verify_strategy": "surveillance_synth.check.verify",
    "verify_counterexample": "surveillance_synth.check.verify",
    "Verdict": "surveillance_synth.check.verify",
    "least_k": "surveillance_synth.check.kstar",
    "Executor": "surveillance_synth.runtime.execution",
    "Decision": "surveillance_synth.runtime.decision",
}

__all__ = [
    "ConcreteCounterexample",
    "Decision",
    "Executor",
    "InputError",
    "LimitReached",
    "Partition",
    "Result",
    "Spec",
    "Strategy",
    "SurveillanceError",
    "SurveillanceGame",
    "Unsuited",
    "Verdict",
    "World",
    "__version__",
    "import_map",
    "least_k",
    "load_counterexample",
    "load_game",
    "load_strategy",
    "load_world",
    "parse_spec",
    "synthesize",
    "verify_counterexample",
    "verify_strategy",
]

if TYPE_CHECKING:  # the names as a type checker sees them (re-exported)
    from surveillance_synth.abstraction.partition import Partition as Partition
    from surveillance_synth.check.kstar import least_k as least_k
    from surveillance_synth.check.verify import Verdict as Verdict
    from surveillance_synth.check.verify import verify_counterexample as verify_counterexample
    from surveillance_synth.check.verify import verify_strategy as verify_strategy
    from surveillance_synth.errors import LimitReached as LimitReached
    from surveillance_synth.errors import SurveillanceError as SurveillanceError
    from surveillance_synth.errors import Unsuited as Unsuited
    from surveillance_synth.formats.errors import InputError as InputError
    from surveillance_synth.formats.nav2_map import import_map as import_map
    from surveillance_synth.formats.world import World as World
    from surveillance_synth.formats.world_file import load_world as load_world
    from surveillance_synth.model.game import SurveillanceGame as SurveillanceGame
    from surveillance_synth.model.game import load_game as load_game
    from surveillance_synth.model.spec import Spec as Spec
    from surveillance_synth.model.spec import parse_spec as parse_spec
    from surveillance_synth.refinement.concrete_counterexample import (
        ConcreteCounterexample as ConcreteCounterexample,
    )
    from surveillance_synth.refinement.concrete_counterexample import (
        load_counterexample as load_counterexample,
    )
    from surveillance_synth.refinement.loop import Result as Result
    from surveillance_synth.refinement.loop import synthesize as synthesize
    from surveillance_synth.runtime.decision import Decision as Decision
    from surveillance_synth.runtime.execution import Executor as Executor
    from surveillance_synth.solve.strategy import Strategy as Strategy
    from surveillance_synth.solve.strategy import load_strategy as load_strategy


def __getattr__(name: str) -> Any:
    """A public name, imported from its module on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'surveillance_synth' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
