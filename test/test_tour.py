"""The README's ten-minute tour runs as written (issue 28, a front door).

The tour's commands are the ``sh`` blocks under its heading in ``README.md``, read with a
CommonMark parser. The first block opens the shell the tour runs in
(``scripts/with_ros_env bash``: loopback DDS, a domain of its own); this test runs the
other blocks, in order and unchanged, as one script in that shell, with ``set -e`` so
that every command must exit 0 (background nodes through the tour's own ``wait``), and
then checks what the tour promises: the game, the strategy, the counterexample, the
least K, the bag and the report of a run in which the spec held.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

ROOT = Path(__file__).resolve().parents[1]
TOUR = "A ten-minute tour"
STEPS = ["A world", "Solve", "Verify", "Run", "Record", "Report"]
#: A bound on the whole tour, for a loaded machine (it takes about 10 s on an idle one).
TIMEOUT = 900.0
#: The test's own lines around the tour: stop at the first command that fails, say
#: which, and tell the test where the tour wrote (its ``$T``).
PROLOGUE = """set -euo pipefail
trap 'echo "tour: exit status $? from: $BASH_COMMAND" >&2' ERR
"""
EPILOGUE = """
printf 'tour-output=%s\\n' "$T"
"""


def tour() -> tuple[list[str], list[str]]:
    """The tour's step headings and its ``sh`` blocks, in the README's order."""
    tokens = MarkdownIt("commonmark").parse((ROOT / "README.md").read_text())
    inside, headings, blocks = False, [], []
    for i, token in enumerate(tokens):
        if token.type == "heading_open":
            level, title = int(token.tag[1:]), tokens[i + 1].content
            if level <= 2:
                inside = level == 2 and title == TOUR
            elif inside:
                headings.append(re.sub(r"^\d+\.\s*", "", title))
        elif inside and token.type == "fence" and token.info.strip() == "sh":
            blocks.append(token.content)
    return headings, blocks


def test_the_tour_walks_from_a_world_to_a_report_in_one_shell() -> None:
    headings, blocks = tour()
    assert headings == STEPS
    assert blocks and blocks[0].split() == ["scripts/with_ros_env", "bash"], blocks[:1]
    assert len(blocks) == 1 + len(STEPS)


def run_session(
    command: list[str], env: dict[str, str], timeout: float = TIMEOUT, what: str = "the tour"
) -> tuple[int, str, str]:
    """Run a shell of the docs in a session of its own; on a timeout stop every process
    it started (its background nodes too) and fail."""
    proc = subprocess.Popen(
        command,
        cwd=ROOT,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"{what} took over {timeout} s:\n{out[-3000:]}\n{err[-5000:]}")
    if proc.returncode != 0:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # the nodes a failed tour left running
    return proc.returncode, out, err


def _output_folder(out: str, err: str) -> Path | None:
    """The tour's ``$T``: from the epilogue, or from the shell's trace if it failed."""
    found = re.findall(r"^tour-output=(\S+)$", out, re.M) or re.findall(r"^\++ T=(\S+)$", err, re.M)
    return Path(found[-1]) if found else None


def test_the_tour_runs_as_written(tmp_path: Path) -> None:
    _, (shell, *steps) = tour()
    script = tmp_path / "tour.sh"
    script.write_text(PROLOGUE + "".join(steps) + EPILOGUE)
    env = dict(os.environ, SURVEILLANCE_RUN_DIR=str(tmp_path / "run"))
    status, out, err = run_session([*shell.split(), "-x", str(script)], env)
    folder = _output_folder(out, err)
    try:
        assert status == 0, f"the tour failed (exit {status}):\n{out[-3000:]}\n{err[-6000:]}"
        assert folder is not None and folder.is_dir(), out[-2000:]
        _check_outputs(folder, out)
    finally:
        if folder is not None and folder.name.startswith("tmp."):
            shutil.rmtree(folder, ignore_errors=True)


def _check_outputs(folder: Path, out: str) -> None:
    """What the tour says each step makes."""
    game = json.loads((folder / "paper5x5.game.json").read_text())
    assert game["format"] == "surveillance-game/1"
    assert len(game["agent"]["moves"]) == 25 - 3  # the free cells of Figure 1
    strategy = json.loads((folder / "p5.strategy.json").read_text())
    assert (strategy["format"], strategy["spec"]) == ("surveillance-strategy/1", "G p5")
    assert strategy["game"] == game
    answer = json.loads((folder / "p2.answer.json").read_text())
    assert answer["realizable"] is False and answer["counterexample"]["nodes"]
    assert "K* = 3" in out  # kstar, as the tour's comment says
    assert out.count("OK: ") == 2  # verify: the strategy and the counterexample
    assert "| evasive | strategy |" in out  # simulate's table
    bag = folder / "run"
    assert (bag / "metadata.yaml").is_file() and len(list(bag.glob("*.mcap"))) == 1
    report = folder / "run-report"
    for name in ("summary.txt", "run.gif", "belief.png"):
        assert (report / name).is_file(), name
    summary = json.loads((report / "summary.json").read_text())
    assert summary["steps"] == 100 and summary["spec_held"] is True, summary
    assert len(list((report / "frames").glob("step_*.png"))) == 101
    assert "spec_held: True" in out  # the summary the tour prints
