"""``surveillance_synth import-map MAP [--overlay OVERLAY] -o WORLD``: a Nav2 map made a world.

The map_server pair (YAML and image) and an overlay in map metres become a
``surveillance-world/1`` file (:mod:`surveillance_synth.formats.nav2_map`). Without an
overlay the agent and the target start where ``--agent-start X,Y`` and ``--target-start
X,Y`` say, or at the documented defaults (:mod:`surveillance_synth.formats.map_starts`),
and a line says where; ``--free`` lists the free cells in map metres instead of writing
a world. The output may not be one of the inputs (the YAML, its image or the overlay).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.files import Files, Read, Written
from surveillance_synth.cli.options import add_map_options, write_output
from surveillance_synth.formats.errors import InputError, one_line

HELP = "make a Nav2 / map_server map (and an overlay) a grid-world file"
FILES = Files(
    reads=(Read("map", "MAP"), Read("overlay", "--overlay")),
    writes=(Written("output", "--output"),),
)


def point(text: str) -> tuple[float, float]:
    """``X,Y`` in map metres (argparse names the option when it fails)."""
    parts = text.split(",")
    try:
        x, y = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected finite X,Y in metres, got {text!r}")
    return x, y


def add_arguments(verb: argparse.ArgumentParser) -> None:
    """The arguments of ``import-map``."""
    verb.add_argument("map", type=Path, help="map_server map YAML (its image: PGM, PNG or BMP)")
    verb.add_argument(
        "-o", "--output", type=Path, help="world file to write (its folder made if missing)"
    )
    verb.add_argument("--json", action="store_true", help="print one JSON object")
    verb.add_argument(
        "--free",
        action="store_true",
        help="list the free cells in map metres (a line a row, at most 100 rows) and stop",
    )
    verb.add_argument(
        "--agent-start",
        type=point,
        metavar="X,Y",
        help="the agent's start in map metres (default without an overlay: the free cell "
        "nearest the map's centre in the largest free area)",
    )
    verb.add_argument(
        "--target-start",
        type=point,
        metavar="X,Y",
        help="the target's start in map metres (default without an overlay: the free cell "
        "farthest from the agent's start, in steps)",
    )
    add_map_options(verb)


def run(args: argparse.Namespace) -> int:
    """Import the map and write the world file; print what was made of it."""
    from surveillance_synth.cli.options import map_options
    from surveillance_synth.formats.map_starts import Starts, free_rows
    from surveillance_synth.formats.nav2_map import down_sample, import_map, load_map

    options = map_options(args)
    if args.free:
        occupancy = load_map(args.map)
        cells = down_sample(
            occupancy,
            options.cell,
            block_fraction=options.block_fraction,
            unknown_free=options.unknown_free,
        )
        print("\n".join(one_line(line) for line in free_rows(cells)))
        return exit_status.OK
    if args.output is None:
        raise InputError("--output: expected the world file to write (or --free to list cells)")
    world, counts = import_map(
        args.map,
        options.overlay,
        options.cell,
        block_fraction=options.block_fraction,
        unknown_free=options.unknown_free,
        starts=Starts(args.agent_start, args.target_start),
    )
    from surveillance_synth.formats.world_file import dump_world

    write_output(args.output, dump_world(world), "--output", "world")
    grid = world.grid
    free = grid.rows * grid.cols - len(grid.obstacles)
    summary = {
        "world": str(args.output),
        "rows": grid.rows,
        "cols": grid.cols,
        "cell_size": world.cell_size,
        "origin": list(world.origin),
        "free_cells": free,
        "blocked_cells": counts["blocked"],
        "unreachable_cells": counts["unreachable"],
        "map_pixels": counts["pixels"],
        "starts": counts["starts"],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{one_line(str(args.output))}: {grid.rows}x{grid.cols} cells of "
            f"{world.cell_size:g} m from {counts['pixels']} pixels, origin "
            f"({world.origin[0]:g}, {world.origin[1]:g}); {free} free, {counts['blocked']} "
            f"blocked, {counts['unreachable']} free but unreachable from the agent's start "
            "(made obstacles)"
        )
        print(counts["starts"])
    return exit_status.OK
