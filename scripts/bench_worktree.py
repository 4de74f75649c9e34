"""A revision's tree for a benchmark's "before" runs: a detached git worktree, removed after.

with baseline_tree("eb576de", tmp) as base:  # None without a revision
...  # run its command line with PYTHONPATH=base/src/surveillance_synth
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextmanager
def baseline_tree(revision: str | None, tmp: Path) -> Iterator[Path | None]:
    """The worktree of ``revision`` under ``tmp`` (None when no revision is given)."""
    if not revision:
        yield None
        return
    base = tmp / "baseline"
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), revision],
        check=True,
        capture_output=True,
    )
    try:
        yield base
    finally:
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
            check=False,
            capture_output=True,
        )
