"""The report's belief plot (matplotlib): belief sizes, the threshold K, the predicates."""

from __future__ import annotations

import atexit
import io
import os
import shutil
import stat
import tempfile
from collections.abc import Sequence
from pathlib import Path

from surveillance_sim.report.frames import label_color
from surveillance_sim.report.palette import AGENT, EXACT, THRESHOLD, UNKNOWN, Color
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


def render_plot(run: Run, width: int = 720, height: int = 320) -> bytes:
    """Belief sizes over the steps against K, and where each predicate held, as a PNG.

    Drawn with matplotlib's Agg canvas (no pyplot, no global figure): the abstract
    belief's size, the exact belief's and its part out of the agent's sight per step,
    the threshold K of ``G pK`` as a labelled horizontal line, and below them one row per
    predicate of the spec marking the steps where it held; one legend for all of it.
    """
    _matplotlib_config()
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415 (see above)
    from matplotlib.figure import Figure  # noqa: PLC0415

    steps = [k for k in run.steps if k in run.executor]
    keys = dict.fromkeys(key for values in run.executor.values() for key in values)
    atoms = run.atoms()
    buchi = {key.removeprefix("visits:") for key in keys if key.startswith("visits:")}
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ratios = [4, max(1.0, 0.6 * len(atoms))] if atoms else [1.0]
    axes = fig.subplots(len(ratios), 1, sharex=True, height_ratios=ratios, squeeze=False)[:, 0]
    ax = axes[0]
    series = (
        ("abstract belief", AGENT, "abstract_size", 1.5),
        ("exact belief", EXACT, "exact_size", 2.5),
        ("exact, out of sight", UNKNOWN, "exact_unknown", 1.2),
    )
    for label, color, key, line_width in series:
        values = [int(run.executor[k].get(key) or 0) for k in steps]
        ax.plot(steps, values, color=_rgb(color), linewidth=line_width, label=label)
    k_value = run.threshold()
    if k_value is not None:
        ax.axhline(k_value, color=_rgb(THRESHOLD), linewidth=2, linestyle="--", label="threshold K")
        ax.annotate(
            f"K = {k_value}",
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
        marks = axes[1]
        names = [f"GF {a}" if a in buchi else f"G {a}" for a in atoms]
        for i, (atom, name) in enumerate(zip(atoms, names, strict=True)):
            held = [k for k in steps if run.executor[k].get(f"holds:{atom}") == "True"]
            spans = [(k - 0.5, n) for k, n in _runs(held)]
            shade = _rgb(label_color(atoms, atom))  # as its cells in the frames
            marks.broken_barh(spans, (i - 0.35, 0.7), color=shade, label=f"{name} held")
        marks.set_yticks(range(len(atoms)), names)
        marks.set_ylim(len(atoms) - 0.4, -0.6)
        marks.tick_params(axis="y", labelsize=7, length=0)
    axes[-1].set_xlabel("step")
    if steps:
        axes[-1].set_xlim(steps[0] - 0.5, max(steps[-1], steps[0] + 1) + 0.5)
    handles = [h for a in axes for h in a.get_legend_handles_labels()[0]]
    ncols = min(len(handles), 6)
    fig.legend(handles=handles, loc="outside upper center", ncols=ncols, fontsize=8, frameon=False)
    out = io.BytesIO()
    fig.savefig(out, format="png", dpi=dpi)
    return out.getvalue()
