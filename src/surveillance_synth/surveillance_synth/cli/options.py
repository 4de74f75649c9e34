"""Options and checks several verbs share: a Nav2 map as the world, limits, writing an output.

Nothing here imports the solver or the map reader: the verbs import those when they run.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from surveillance_synth.formats.errors import InputError

if TYPE_CHECKING:
    from surveillance_synth.formats.inputs import MapOptions
    from surveillance_synth.refinement.budget import Budget


def add_map_options(verb: argparse.ArgumentParser, *, required: bool = False) -> None:
    """The options that make a map_server map a world (:class:`MapOptions`)."""
    group = verb.add_argument_group("a map_server map (Nav2) as the world")
    group.add_argument(
        "--overlay",
        type=Path,
        required=required,
        help="surveillance-overlay/1 file: starts, labels and partitions in map metres; "
        "the file given is then a map_server map YAML",
    )
    group.add_argument("--cell", type=float, default=1.0, help="cell size in metres (default 1.0)")
    group.add_argument(
        "--block-fraction",
        type=float,
        default=0.0,
        help="a cell is blocked when more than this fraction of its pixels is occupied or "
        "unknown (default 0: any)",
    )
    group.add_argument(
        "--unknown",
        choices=("blocked", "free"),
        default="blocked",
        help="unknown map space (default: blocked, as an obstacle)",
    )


def map_options(args: argparse.Namespace) -> MapOptions:
    """The :class:`MapOptions` of the parsed ``args``, checked (one-line errors)."""
    from surveillance_synth.formats.inputs import MapOptions

    cell, fraction = args.cell, args.block_fraction
    if not (cell > 0 and math.isfinite(cell)):
        raise InputError(f"--cell: expected a positive number of metres, got {cell}")
    if not 0.0 <= fraction < 1.0:
        raise InputError(f"--block-fraction: expected a fraction in [0, 1), got {fraction}")
    return MapOptions(args.overlay, cell, fraction, args.unknown == "free")


def add_memory_option(verb: argparse.ArgumentParser) -> None:
    """``--max-memory MB``: the peak memory a solve may reach (default: a share of RAM)."""
    verb.add_argument(
        "--max-memory",
        type=float,
        metavar="MB",
        help="give up when the process's memory passes this many MB "
        "(default: three quarters of this machine's RAM)",
    )


def add_cluster_options(verb: argparse.ArgumentParser, jobs: str) -> None:
    """``--jobs N`` (worker processes of the local cluster) and ``--scheduler ADDRESS``."""
    verb.add_argument("--jobs", type=int, help=jobs)
    verb.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the tasks on the Dask cluster of this scheduler (tcp://HOST:PORT, started "
        "with 'dask scheduler' and 'dask worker'; default: a local cluster of --jobs processes)",
    )


def max_memory(args: argparse.Namespace) -> int:
    """The ``--max-memory`` bound in bytes (checked positive), or the default share."""
    from surveillance_synth.refinement.budget import default_max_memory

    check_positive(args, "max_memory")
    return default_max_memory() if args.max_memory is None else int(args.max_memory * 2**20)


def loading_budget(args: argparse.Namespace, memory: int, started: float) -> Budget:
    """The limits of loading the game: ``--time-limit`` from ``started``, ``memory`` bytes.

    The same clock as the solve that follows, so a load that eats the time limit leaves
    none (``loading the game (phase: ...)`` names where it stopped).
    """
    from surveillance_synth.refinement import budget

    limit = getattr(args, "time_limit", None)
    return budget.Budget(limit, max_memory=memory, status=budget.Status(started=started))


def check_positive(args: argparse.Namespace, *names: str) -> None:
    """Each option of ``names`` given is a positive finite number (one-line errors)."""
    for name in names:
        value = getattr(args, name)
        if value is not None and not (value > 0 and math.isfinite(value)):
            raise InputError(f"--{name.replace('_', '-')}: expected a positive number, got {value}")


def write_output(path: Path, data: str, option: str, what: str) -> None:
    """Write ``data`` to ``path`` atomically, unless it is a file this command read."""
    from surveillance_synth.formats.files.reading import refuse_input_as_output
    from surveillance_synth.formats.files.writing import write_atomic

    refuse_input_as_output(path, option)
    try:
        write_atomic(path, data)
    except OSError as exc:
        raise InputError(f"{path}: cannot write {what}: {exc.strerror or exc}") from None
