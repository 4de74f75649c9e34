"""The report's belief plot (matplotlib): belief sizes, the threshold K, the predicates."""

from __future__ import annotations

import atexit
import io
import os
import shutil
import stat
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from surveillance_sim.report.frames import label_color
from surveillance_sim.report.palette import AGENT, EXACT, PREDICATES, THRESHOLD, UNKNOWN, Color
from surveillance_sim.report.run import Run


def matplotlib_folder() -> str:
    """The folder the report gives matplotlib for its config and cache.

    matplotlib keeps the list of the machine's fonts there (``~/.cache/matplotlib`` by
    default); the report leaves the user's home alone and uses
    ``$TMPDIR/surveillance-report-matplotlib-UID`` instead, made private (0700), so the
    list is made once, not on every run (half a second on a loaded machine,
    bench/report.md). A folder of that name that is not a private folder of this user
    is not trusted (matplotlib reads a ``matplotlibrc`` from it): then a new temporary
    folder, removed at exit, serves this run.
    """
    folder = Path(tempfile.gettempdir()) / f"surveillance-report-matplotlib-{os.getuid()}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        info = folder.lstat()
        mine = stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid()
        if mine and info.st_mode & 0o077 == 0:
            return str(folder)
    except OSError:
        pass
    private = tempfile.mkdtemp(prefix="report-matplotlib-")
    atexit.register(shutil.rmtree, private, ignore_errors=True)
    return private


def _matplotlib_config() -> None:
    """Give matplotlib :func:`matplotlib_folder`, unless ``MPLCONFIGDIR`` names one."""
    if "MPLCONFIGDIR" not in os.environ:
        os.environ["MPLCONFIGDIR"] = matplotlib_folder()


def _rgb(color: Color) -> tuple[float, float, float]:
    return color[0] / 255, color[1] / 255, color[2] / 255


def _runs(steps: Sequence[int]) -> list[tuple[int, int]]:
    """Consecutive steps as ``(first, count)`` spans."""
    spans: list[tuple[int, int]] = []
    for k in steps:
        if spans and spans[-1][0] + spans[-1][1] == k:
            spans[-1] = (spans[-1][0], spans[-1][1] + 1)
        else:
            spans.append((k, 1))
    return spans


#: A drone's line in a team's plot, in turn (the union is :data:`EXACT`, thick).
DRONE_COLOURS: tuple[Color, ...] = (AGENT, *PREDICATES, UNKNOWN)


@dataclass(frozen=True)
class Series:
    """One line of the belief plot: its legend label, colour, width and points."""

    label: str
    color: Color
    width: float
    xs: list[float]
    ys: list[int]


def x_label(run: Run) -> str:
    """The plot's x axis: seconds since the first decision on time, else steps."""
    return "time (s)" if run.continuous else "step"


def x_of(run: Run, steps: Sequence[int], times: Mapping[int, float] | None = None) -> list[float]:
    """Where ``steps`` go on the x axis: the step, or on time its seconds.

    Seconds since the run's first decision, at ``run.decided_at`` or at ``times`` (a
    drone's own decisions' receive times).
    """
    if not run.continuous:
        return [float(k) for k in steps]
    t0 = min(run.decided_at.values())
    at = run.decided_at if times is None else times
    return [at[k] - t0 for k in steps]


def plot_series(run: Run) -> list[Series]:
    """The plot's lines: one drone's three belief sizes; a team's drones and its union.

    A team (``run.team``): each drone's exact belief size over its own decisions, named
    by the drone, and the union of the drones' beliefs (``run.exact``, the frames'
    orange).
    """
    if run.team:
        out = []
        for i, (name, statuses) in enumerate(run.team.items()):
            times = run.drone_decided_at.get(name, {}) if run.continuous else None
            steps = sorted(k for k in statuses if times is None or k in times)
            ys = [int(statuses[k].get("exact_size") or 0) for k in steps]
            colour = DRONE_COLOURS[i % len(DRONE_COLOURS)]
            out.append(Series(f"{name}: exact belief", colour, 1.2, x_of(run, steps, times), ys))
        union = sorted(run.exact)
        ys = [len(run.exact[k]) for k in union]
        out.append(Series("team: union of the beliefs", EXACT, 2.5, x_of(run, union), ys))
        return out
    steps = [k for k in run.steps if k in run.executor]
    xs = x_of(run, steps)
    series = (
        ("abstract belief", AGENT, "abstract_size", 1.5),
        ("exact belief", EXACT, "exact_size", 2.5),
        ("exact, out of sight", UNKNOWN, "exact_unknown", 1.2),
    )
    return [
        Series(label, color, width, xs, [int(run.executor[k].get(key) or 0) for k in steps])
        for label, color, key, width in series
    ]


def threshold_line(run: Run, bound: int | None = None) -> tuple[str, int] | None:
    """The dashed line of the plot: a team's composed bound, else the K of ``G pK``."""
    if run.team:
        return None if bound is None else (f"team bound = {bound}", bound)
    k = run.threshold()
    return None if k is None else (f"K = {k}", k)


def render_plot(run: Run, width: int = 720, height: int = 320, bound: int | None = None) -> bytes:
    """Belief sizes over the steps against K, and where each predicate held, as a PNG.

    Drawn with matplotlib's Agg canvas (no pyplot, no global figure): the lines of
    :func:`plot_series`, the threshold of :func:`threshold_line` as a labelled
    horizontal line, and below them (one drone) one row per predicate of the spec
    marking where it held; one legend for all of it. The x axis is :func:`x_label`'s.
    """
    _matplotlib_config()
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415 (see above)
    from matplotlib.figure import Figure  # noqa: PLC0415

    steps = [k for k in run.steps if k in run.executor]
    atoms = [] if run.team else run.atoms()
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ratios = [4, max(1.0, 0.6 * len(atoms))] if atoms else [1.0]
    axes = fig.subplots(len(ratios), 1, sharex=True, height_ratios=ratios, squeeze=False)[:, 0]
    ax = axes[0]
    lines = plot_series(run)
    for line in lines:
        ax.plot(line.xs, line.ys, color=_rgb(line.color), linewidth=line.width, label=line.label)
    threshold = threshold_line(run, bound)
    if threshold is not None:
        words, k_value = threshold
        name = "team's composed bound" if run.team else "threshold K"
        ax.axhline(k_value, color=_rgb(THRESHOLD), linewidth=2, linestyle="--", label=name)
        ax.annotate(
            words,
            (1, k_value),
            xycoords=("axes fraction", "data"),
            xytext=(-4, 3),
            textcoords="offset points",
            ha="right",
            color=_rgb(THRESHOLD),
            fontsize=8,
        )
    ax.set_ylabel("cells")
    ax.set_ylim(bottom=0)
    ax.margins(x=0)
    if atoms:
        _marks(axes[1], run, atoms, steps)
    axes[-1].set_xlabel(x_label(run))
    every = [x for line in lines for x in line.xs]
    if every and not run.continuous:
        axes[-1].set_xlim(min(every) - 0.5, max(*every, min(every) + 1) + 0.5)
    elif every:
        axes[-1].set_xlim(min(0.0, *every), max(*every, 1.0))
    handles = [h for a in axes for h in a.get_legend_handles_labels()[0]]
    ncols = min(len(handles), 6 if not run.team else 3)
    fig.legend(handles=handles, loc="outside upper center", ncols=ncols, fontsize=8, frameon=False)
    out = io.BytesIO()
    fig.savefig(out, format="png", dpi=dpi)
    return out.getvalue()


def _marks(marks: Any, run: Run, atoms: list[str], steps: list[int]) -> None:
    """One row a predicate of the spec on the axes ``marks``: where it held.

    In lockstep a bar a run of steps; on time from each decision where it held to the
    next decision.
    """
    keys = dict.fromkeys(key for values in run.executor.values() for key in values)
    buchi = {key.removeprefix("visits:") for key in keys if key.startswith("visits:")}
    xs = x_of(run, steps)
    names = [f"GF {a}" if a in buchi else f"G {a}" for a in atoms]
    ends = [*xs[1:], xs[-1] + 1.0] if xs else []
    for i, (atom, name) in enumerate(zip(atoms, names, strict=True)):
        held = [j for j, k in enumerate(steps) if run.executor[k].get(f"holds:{atom}") == "True"]
        if run.continuous:
            spans = [(xs[j], ends[j] - xs[j]) for j in held]
        else:
            spans = [(k - 0.5, n) for k, n in _runs([steps[j] for j in held])]
        shade = _rgb(label_color(atoms, atom))  # as its cells in the frames
        marks.broken_barh(spans, (i - 0.35, 0.7), color=shade, label=f"{name} held")
    marks.set_yticks(range(len(atoms)), names)
    marks.set_ylim(len(atoms) - 0.4, -0.6)
    marks.tick_params(axis="y", labelsize=7, length=0)
