"""Reading a file from outside: a regular file, bounded in size, strictly UTF-8.

Only regular files are opened (a FIFO, a device, a directory is refused before it is
opened), at most :func:`~surveillance_synth.formats.files.limits.max_file_bytes` bytes.
The files read are remembered so that a command refuses to write over one of its
inputs (:func:`refuse_input_as_output`).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from surveillance_synth.formats.errors import InputError, shown
from surveillance_synth.formats.files.limits import max_file_bytes

#: (device, inode) of every file :func:`read_bytes` has read since :func:`forget_reads`.
_READ: set[tuple[int, int]] = set()


def read_bytes(
    path: Path | str,
    what: str,
    error: type[InputError] = InputError,
    *,
    limit: int | None = None,
) -> bytes:
    """The bytes of the regular file ``path``, refused beyond ``limit`` bytes (one-line errors).

    ``what`` names the file's role ("game file", "map image"); ``limit`` defaults to
    :func:`max_file_bytes`.
    """
    p = Path(path)
    head = f"{p}: "
    limit = max_file_bytes() if limit is None else min(limit, max_file_bytes())
    try:
        info = p.stat()
        if not stat.S_ISREG(info.st_mode):
            kind = "a directory" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise error(f"{head}{what} is {kind}")
        if info.st_size > limit:
            raise error(
                f"{head}{what} is larger than {_megabytes(limit)} "
                "(--max-file-mb or SURVEILLANCE_MAX_FILE_MB raises the bound)"
            )
        # O_NONBLOCK: should the path have become a FIFO since, opening does not wait
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as stream:
            opened = os.fstat(stream.fileno())
            _READ.add((opened.st_dev, opened.st_ino))
            data = stream.read(info.st_size + 1)
    except InputError:
        raise
    except ValueError:  # a NUL in the path
        raise error(f"{shown(str(p))}: cannot read {what}: a NUL character in the name") from None
    except OSError as exc:
        raise error(f"{head}cannot read {what}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise error(f"{head}{what} is larger than {_megabytes(limit)}")
    return data


def forget_reads() -> None:
    """Start a new command: no file counts as read yet (see :func:`refuse_input_as_output`)."""
    _READ.clear()


def refuse_input_as_output(path: Path | str, option: str) -> None:
    """Refuse to write ``path`` when it is a file this command has read (same inode).

    ``import-map MAP.yaml -o MAP.yaml`` (or ``-o`` its image) and ``solve WORLD
    --strategy-out WORLD`` would otherwise replace an input without a word. Links are
    followed, as the writer follows them.
    """
    try:
        info = Path(path).stat()
    except (OSError, ValueError):
        return  # nothing there yet (or no such name): not an input
    if (info.st_dev, info.st_ino) in _READ:
        raise InputError(
            f"{option}: {shown(str(path))} is one of this command's inputs; "
            "expected a new file or another output"
        )


def read_text(
    path: Path | str,
    what: str,
    error: type[InputError] = InputError,
    *,
    limit: int | None = None,
) -> str:
    """The UTF-8 text of ``path`` (:func:`read_bytes`), strictly decoded (one-line errors)."""
    data = read_bytes(path, what, error, limit=limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{Path(path)}: {what} is not UTF-8 text (byte {exc.start})") from None


def _megabytes(n: int) -> str:
    return f"{n / 2**20:.6g} MB"
