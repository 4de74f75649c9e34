"""``surveillance_synth export WORLD``: a world as a ``surveillance-game/1`` file (CONTRACT §1)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.options import add_map_options

HELP = "print the surveillance-game/1 form of a world"


def add_arguments(verb: argparse.ArgumentParser) -> None:
    """The arguments of ``export``."""
    verb.add_argument("world", type=Path, help="surveillance-world/1 grid-world file")
    verb.add_argument(
        "--drones",
        metavar="NAMES",
        help="a team world: the team game of only these drones (comma-separated names)",
    )
    add_map_options(verb)


def run(args: argparse.Namespace) -> int:
    """Print the game as one line of JSON."""
    from surveillance_synth.cli.options import map_options
    from surveillance_synth.formats.loaders import load_world_or_map, only_drones

    world = load_world_or_map(args.world, map_options(args))
    if args.drones is not None:
        world = only_drones(world, args.drones.split(","), args.world)
    sys.stdout.write(json.dumps(world.to_game().to_json(), separators=(",", ":")))
    sys.stdout.flush()
    return exit_status.OK
