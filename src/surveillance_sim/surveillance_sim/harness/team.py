"""Starting a team: the team simulator and one executor a drone, each in its namespace.

:func:`team_nodes` says which nodes a team world runs (one executor a region, running
the region's strategy, listening to every other drone as a peer); :func:`start_team`
starts them as processes from their installed executables (:mod:`.processes`). The
script ``scripts/team_launch.py`` and the tests start teams through here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from surveillance_sim.harness.processes import NodeProcess


@dataclass(frozen=True)
class TeamNode:
    """One process of a team: its package, executable and ROS arguments."""

    package: str
    name: str
    ros_args: tuple[str, ...]


def team_nodes(
    world: Path,
    strategies: Mapping[str, Path],
    *,
    margin: int = 0,
    sim_params: Sequence[str] = (),
    executor_params: Sequence[str] = (),
    peers: bool = True,
) -> list[TeamNode]:
    """The team simulator and an executor for each region of ``strategies`` (name: file).

    The drone of region ``r`` is namespace ``drone_<r>``; with ``peers`` its executor
    hears every other drone as a peer.
    """
    names = [f"drone_{r}" for r in strategies]
    nodes = [
        TeamNode(
            "surveillance_sim",
            "team_sim_node",
            (
                "-p",
                f"world:={world}",
                "-p",
                f"margin:={margin}",
                "-p",
                f"drones:={_list(names)}",
                *_params(sim_params),
            ),
        )
    ]
    for name, path in zip(names, strategies.values(), strict=True):
        heard = [n for n in names if n != name and peers]
        nodes.append(
            TeamNode(
                "surveillance_synth",
                "executor_node",
                (
                    "-r",
                    f"__ns:=/{name}",
                    "-p",
                    f"strategy:={path}",
                    "-p",
                    f"world:={world}",
                    "-p",
                    f"peers:={_list(heard or [''])}",
                    "-p",
                    "sources:=['/team_sim_node']",
                    *_params(executor_params),
                ),
            )
        )
    return nodes


def on_time_params(
    target_speed_mps: float = 0.2, real_time_factor: float = 3.0
) -> tuple[list[str], list[str]]:
    """The simulator's and the executors' parameters for a team on time (``clock:=time``).

    The simulator flies the team in continuous time at ``real_time_factor``, the target
    at ``target_speed_mps`` m/s; each executor runs on the simulator's clock and is told the
    target's top speed (the game's time assumption: one cell a step).
    """
    sim = ["mode:=continuous", f"real_time_factor:={real_time_factor:g}"]
    sim.append(f"target_speed_mps:={target_speed_mps:g}")
    executor = ["clock:=time", "use_sim_time:=true", f"target_max_speed:={target_speed_mps:g}"]
    executor += ["detection_timeout:=0.3", "altitude:=2.0", "setpoint_rate_hz:=5.0"]
    return sim, executor


def _list(names: Sequence[str]) -> str:
    return "[" + ", ".join(f"'{n}'" for n in names) + "]"


def _params(params: Sequence[str]) -> list[str]:
    out: list[str] = []
    for p in params:
        out += ["-p", p]
    return out


def start_team(
    nodes: Sequence[TeamNode],
    start: Callable[..., NodeProcess],
) -> list[NodeProcess]:
    """Start every node of the team with ``start(package, name, ros_args=...)``."""
    return [start(n.package, n.name, ros_args=list(n.ros_args)) for n in nodes]
