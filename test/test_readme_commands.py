"""Every command of the README runs from a clone, without an overlay written by hand.

The README's ``sh`` blocks, read with a CommonMark parser, are of three kinds, and a new
block of another kind fails here until this test knows how to run it:

- the ten-minute tour's (``test_tour.py`` runs them as written, in order);
- "Two commands" (``make demo``, ``make test``): each is a target of the Makefile that
  ``make -n`` resolves (``make test`` runs this suite, so it cannot run inside it, and
  CI runs it; ``make demo`` is not run here);
- "On a cluster": run here as written in the tour's shell (``scripts/with_ros_env``),
  with ``set -e``, on a free port instead of 8786 (other runs on this machine may hold
  that one), and checked for what it says it makes: a world from the example map with
  the default starts, and the regions' proofs through a Dask scheduler and worker.

No block names an overlay: a first look needs none.
"""

from __future__ import annotations

import os
import socket
import subprocess
from pathlib import Path

from markdown_it import MarkdownIt
from test_tour import run_session, tour

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 600.0


def blocks_by_heading() -> dict[str, list[str]]:
    """The README's ``sh`` blocks under their nearest level-2 heading."""
    tokens = MarkdownIt("commonmark").parse((ROOT / "README.md").read_text())
    heading, out = "", {}
    for i, token in enumerate(tokens):
        if token.type == "heading_open" and token.tag == "h2":
            heading = tokens[i + 1].content
        elif token.type == "fence" and token.info.strip() == "sh":
            out.setdefault(heading, []).append(token.content)
    return out


def test_every_readme_block_is_one_this_suite_runs_and_none_needs_an_overlay() -> None:
    blocks = blocks_by_heading()
    assert set(blocks) == {"Two commands", "A ten-minute tour", "On a cluster"}, set(blocks)
    assert blocks["A ten-minute tour"] == tour()[1]  # run by test_tour.py
    assert all("--overlay" not in b for bs in blocks.values() for b in bs)


def test_the_two_commands_are_targets_of_the_makefile() -> None:
    (block,) = blocks_by_heading()["Two commands"]
    commands = [line.split("#")[0].split() for line in block.splitlines() if line.strip()]
    assert commands == [["make", "demo"], ["make", "test"]]
    for command in commands:
        done = subprocess.run(
            [*command, "-n"], cwd=ROOT, capture_output=True, text=True, check=False
        )
        assert done.returncode == 0, done.stderr


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_the_cluster_block_runs_from_the_example_map_without_an_overlay(tmp_path: Path) -> None:
    (block,) = blocks_by_heading()["On a cluster"]
    port = free_port()
    assert block.count("8786") == 3
    script = tmp_path / "cluster.sh"
    script.write_text(
        "set -euo pipefail\n"
        "trap 'kill $(jobs -p) 2>/dev/null || true' EXIT\n"
        + block.replace("8786", str(port))
        + 'printf "cluster-output=%s\\n" "$T"\n'
    )
    env = dict(os.environ, TMPDIR=str(tmp_path))
    status, out, err = run_session(
        ["scripts/with_ros_env", "bash", str(script)], env, TIMEOUT, "the cluster block"
    )
    assert status == 0, out[-3000:] + err[-3000:]
    said = [line for line in out.splitlines() if line.startswith("cluster-output=")]
    folder = Path(said[-1].split("=", 1)[1])
    assert "starts: agent (1.75, 1.75) [the free cell nearest the map's centre]" in out
    assert (folder / "flat.yaml").is_file()
    assert "team: one drone a region keeps at most" in out
    proofs = {p.name for p in (folder / "proofs").iterdir()}
    assert {"region-a.game.json", "region-a.strategy.json", "search.json"} <= proofs
