"""``surveillance_synth export WORLD``: a world as a ``surveillance-game/1`` file (CONTRACT §1)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.files import Files, Read
from surveillance_synth.cli.options import add_map_options
from surveillance_synth.formats.errors import GameError, InputError

if TYPE_CHECKING:
    from surveillance_synth.formats.world_file import World
    from surveillance_synth.model.game import SurveillanceGame

HELP = "print the surveillance-game/1 form of a world"
FILES = Files(reads=(Read("world", "WORLD"), Read("overlay", "--overlay")))


def add_arguments(verb: argparse.ArgumentParser) -> None:
    """The arguments of ``export``."""
    verb.add_argument("world", type=Path, help="surveillance-world/1 grid-world file")
    verb.add_argument(
        "--drones",
        metavar="NAMES",
        help="a team world: the team game of only these drones (comma-separated names)",
    )
    verb.add_argument(
        "--region",
        metavar="NAME",
        help="the game of one of the world's regions and its drone (docs/teams-and-regions.md)",
    )
    verb.add_argument(
        "--margin", type=int, default=0, help="with --region: cells the drone may fly beyond it"
    )
    add_map_options(verb)


def run(args: argparse.Namespace) -> int:
    """Print the game as one line of JSON."""
    from surveillance_synth.cli.options import map_options
    from surveillance_synth.formats.inputs import load_world_or_map, only_drones

    world = load_world_or_map(args.world, map_options(args))
    if args.drones is not None:
        world = only_drones(world, args.drones.split(","), args.world)
    try:
        game = _game(world, args)
    except GameError as exc:  # a team's or a region's game: drones, labels, size, start
        raise InputError(f"{args.world}: {exc}") from None
    sys.stdout.write(json.dumps(game.to_json(), separators=(",", ":")))
    sys.stdout.flush()
    return exit_status.OK


def _game(world: World, args: argparse.Namespace) -> SurveillanceGame:
    """The world's game, or the game of its region ``--region``."""
    if args.region is None:
        return world.to_game()
    from surveillance_synth.check.composition import named_region_game

    return named_region_game(world, args.region, args.margin, str(args.world))
