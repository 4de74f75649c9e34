"""The parameters that name a node's world: a world file, or a Nav2 map with its overlay.

``world`` is a ``surveillance-world/1`` file, or a map_server map YAML when ``overlay``
names its ``surveillance-overlay/1`` file (:mod:`surveillance_synth.formats.nav2_map`).
``cell_size`` is the cell in metres: for a map, the cell it is down-sampled to; for a
world, it must agree with the world's own ``geometry`` when the world gives one. The
geometry in the map frame (cell size and origin) goes into every message.

ROS-free: the parameters are a table (:func:`world_params`) that a node of either
package declares with :func:`surveillance_msgs_py.params.declare_params`, and
:func:`load_world` turns their values into the world.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from surveillance_msgs_py.grid import GridGeometry
from surveillance_msgs_py.param_table import Param
from surveillance_synth.formats.errors import InputError
from surveillance_synth.formats.inputs import MapOptions, load_world_or_map
from surveillance_synth.formats.world_file import World


def world_params(world_help: str) -> tuple[Param, ...]:
    """``world``, ``overlay``, ``cell_size``, ``block_fraction`` and ``unknown``."""
    return (
        Param("world", "", world_help),
        Param(
            "overlay",
            "",
            "surveillance-overlay/1 file: 'world' is then a Nav2 / map_server map YAML.",
        ),
        Param(
            "cell_size",
            0.0,
            "Metres a cell: a map's cells, or the world's (0: the world's geometry, else 1).",
            0.0,
            1000.0,
        ),
        Param(
            "block_fraction",
            0.0,
            "A map: a cell is blocked above this share of bad pixels.",
            0.0,
            0.999,
        ),
        Param("unknown", "blocked", "A map: unknown space is 'blocked' or 'free'."),
    )


def load_world(values: Mapping[str, Any], *, team: bool = False) -> World | None:
    """The world the parameters' ``values`` name (None when ``world`` is empty); one-line errors.

    A team world is refused unless ``team`` (the team's simulator, a region's executor).
    """
    path = str(values["world"])
    overlay = str(values["overlay"])
    cell = float(values["cell_size"])
    unknown = str(values["unknown"])
    if unknown not in ("blocked", "free"):
        raise InputError(f"unknown: expected 'blocked' or 'free', got {unknown!r}")
    if not path:
        if overlay:
            raise InputError("overlay: given without a map (parameter 'world')")
        return None
    if overlay:
        options = MapOptions(
            Path(overlay), cell or 1.0, float(values["block_fraction"]), unknown == "free"
        )
        return load_world_or_map(path, options)
    world = load_world_or_map(path)
    if world.team is not None and not team:
        raise InputError(
            f"world: {path} is a team world; the nodes run one drone's world "
            "(a team's drones each run their region's strategy, see docs/teams-and-regions.md)"
        )
    if cell and world.cell_size is not None and cell != world.cell_size:
        raise InputError(
            f"cell_size: {cell:g} m, but {path} has cells of {world.cell_size:g} m (geometry)"
        )
    if cell:
        world.cell_size = cell
    return world


def world_geometry(world: World, frame: str) -> GridGeometry:
    """The grid geometry of ``world`` in ``frame`` (1 m cells at the origin by default)."""
    grid = world.grid
    cell = world.cell_size if world.cell_size is not None else 1.0
    return GridGeometry(grid.rows, grid.cols, cell, frame, world.origin)
