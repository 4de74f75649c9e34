"""``surveillance_synth import-map MAP --overlay OVERLAY -o WORLD``: a Nav2 map made a world.

The map_server pair (YAML and image) and an overlay in map metres become a
``surveillance-world/1`` file (:mod:`surveillance_synth.formats.nav2_map`). The output
may not be one of the inputs (the YAML, its image or the overlay).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.files import Files, Read, Written
from surveillance_synth.cli.options import add_map_options, write_output
from surveillance_synth.formats.errors import one_line

HELP = "make a Nav2 / map_server map and an overlay a grid-world file"
FILES = Files(
    reads=(Read("map", "MAP"), Read("overlay", "--overlay")),
    writes=(Written("output", "--output"),),
)


def add_arguments(verb: argparse.ArgumentParser) -> None:
    """The arguments of ``import-map``."""
    verb.add_argument("map", type=Path, help="map_server map YAML (its image: PGM, PNG or BMP)")
    verb.add_argument("-o", "--output", type=Path, required=True, help="world file to write")
    verb.add_argument("--json", action="store_true", help="print one JSON object")
    add_map_options(verb, required=True)


def run(args: argparse.Namespace) -> int:
    """Import the map and write the world file; print what was made of it."""
    from surveillance_synth.cli.options import map_options
    from surveillance_synth.formats.nav2_map import import_map
    from surveillance_synth.formats.world_file import dump_world

    options = map_options(args)
    assert options.overlay is not None
    world, counts = import_map(
        args.map,
        options.overlay,
        options.cell,
        block_fraction=options.block_fraction,
        unknown_free=options.unknown_free,
    )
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
    return exit_status.OK
