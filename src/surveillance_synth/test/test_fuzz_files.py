"""A seeded fuzz test of every file the command line reads (issue 12).

Valid world, game, partition and strategy files are mutated (truncation, byte flips, bit
flips, deep nesting, huge numbers, numbers of the wrong kind) and given to the command
line in process. Every input must end in an answer (exit 0, or 1 for a strategy
``verify`` finds wrong, or 3 for a time limit) or in exactly one line on stderr with exit
2, never an exception; and each must finish within a bound (a watchdog, generous: the
point is that nothing hangs or grinds, not how fast it is).
"""

from __future__ import annotations

import contextlib
import io
import json
import random
import re
import signal
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType

import pytest

from surveillance_synth import cli
from synth_testlib import PAPER5X5

WORLD = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds" / "paper5x5.yaml"
#: Seconds any one input may take (watchdog).
BOUND = 30
CASES = 150


class Overrun(Exception):  # noqa: N818
    """An input took longer than :data:`BOUND`."""


@contextlib.contextmanager
def watchdog(seconds: int) -> Iterator[None]:
    def fire(signum: int, frame: FrameType | None) -> None:
        raise Overrun(f"an input took more than {seconds} s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def mutations(rng: random.Random) -> list[tuple[str, Callable[[bytes], bytes]]]:
    def truncate(b: bytes) -> bytes:
        return b[: rng.randrange(len(b))]

    def flip_bytes(b: bytes) -> bytes:
        out = bytearray(b)
        for _ in range(rng.randint(1, 8)):
            out[rng.randrange(len(out))] = rng.randrange(256)
        return bytes(out)

    def flip_bits(b: bytes) -> bytes:
        out = bytearray(b)
        for _ in range(rng.randint(1, 8)):
            out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
        return bytes(out)

    def nest(b: bytes) -> bytes:
        numbers = [m.span() for m in re.finditer(rb"\d+", b)]
        i, j = rng.choice(numbers)
        depth = rng.choice([50, 1000, 100_000])
        return b[:i] + b"[" * depth + b[i:j] + b"]" * depth + b[j:]

    def huge(b: bytes) -> bytes:
        numbers = [m.span() for m in re.finditer(rb"\d+", b)]
        i, j = rng.choice(numbers)
        big = rng.choice([b"9" * 5000, b"1e400", b"-1", b"1.5", b"99999999999", b"NaN", b"true"])
        return b[:i] + big + b[j:]

    return [
        ("truncate", truncate),
        ("bytes", flip_bytes),
        ("bits", flip_bits),
        ("nest", nest),
        ("huge", huge),
    ]


def run(args: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(args)
        except SystemExit as exc:  # argparse
            code = int(exc.code or 0)
    return code, err.getvalue()


@pytest.fixture(scope="module")
def originals(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[bytes, list[str]]]:
    """Each kind of file: its valid bytes and the command that reads it (FILE for it)."""
    folder = tmp_path_factory.mktemp("originals")
    strategy = folder / "s.json"
    code, err = run(["solve", str(PAPER5X5), "--spec", "G p5", "--strategy-out", str(strategy)])
    assert code == 0, err
    partition = json.dumps([list(range(0, 10)), list(range(10, 22))]).encode()
    limit = ["--time-limit", "10"]
    return {
        "world": (WORLD.read_bytes(), ["solve", "FILE", "--spec", "G p5", *limit]),
        "game": (PAPER5X5.read_bytes(), ["solve", "FILE", "--spec", "G p5", *limit]),
        "partition": (
            partition,
            ["solve", str(PAPER5X5), "--spec", "G p5", "--partition", "FILE", *limit],
        ),
        "strategy": (strategy.read_bytes(), ["verify", str(PAPER5X5), "FILE", "--spec", "G p5"]),
    }


@pytest.mark.parametrize("kind", ["world", "game", "partition", "strategy"])
def test_mutated_files_end_in_an_answer_or_one_line(
    kind: str, originals: dict[str, tuple[bytes, list[str]]], tmp_path: Path
) -> None:
    rng = random.Random(f"fuzz-{kind}")
    content, template = originals[kind]
    suffix = ".yaml" if kind == "world" else ".json"
    tried: dict[str, int] = {}
    outcomes: dict[int, int] = {}
    for case in range(CASES):
        name, mutate = rng.choice(mutations(rng))
        data = mutate(content)
        path = tmp_path / f"{kind}-{case}{suffix}"
        path.write_bytes(data)
        args = [str(path) if a == "FILE" else a for a in template]
        with watchdog(BOUND):
            code, err = run(args)
        what = f"{kind} case {case} ({name}): exit {code}, stderr {err[-500:]!r}"
        assert code in (0, 1, 2, 3), what
        assert "Traceback" not in err, what
        if code == 1:
            assert kind == "strategy" and err == "", what
        if code == 2:
            assert err.count("\n") == 1 and err.startswith("surveillance_synth: error: "), what
            assert str(path) in err, what  # the line names the file
        tried[name] = tried.get(name, 0) + 1
        outcomes[code] = outcomes.get(code, 0) + 1
    assert len(tried) == 5  # every kind of mutation was tried
    assert outcomes.get(2, 0) >= CASES // 3, outcomes  # most mutations break the file
