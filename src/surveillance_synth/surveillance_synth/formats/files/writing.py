"""Writing a file whole: a temporary file in the target's folder, renamed over it."""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path


def write_atomic(path: Path | str, data: str | bytes, *, sync: bool = True) -> None:
    """Write ``data`` to ``path`` through a temporary file in its folder and a rename.

    On any failure (a full disk, a signal) the temporary file is removed and ``path``
    keeps its old content, or stays absent; the OSError is raised for the caller to
    report. ``sync`` flushes the data to the disk before the rename (it survives a
    power cut too); many small files of one report may skip it.
    """
    p = Path(path)
    if not p.name:
        raise IsADirectoryError(errno.EISDIR, "not a file name", str(p))
    if p.is_symlink():
        if not p.exists():
            raise FileNotFoundError(errno.ENOENT, "a symbolic link to nothing", str(p))
        p = p.resolve()  # replace what the link points to, not the link
    if p.exists() and not p.is_file():
        raise IsADirectoryError(
            errno.EISDIR if p.is_dir() else errno.EINVAL, "not a regular file", str(p)
        )
    raw = data.encode("utf-8") if isinstance(data, str) else data
    import tempfile  # noqa: PLC0415 (only to write; most reads never do)

    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent or ".")
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(raw)
            stream.flush()
            if sync:
                os.fsync(stream.fileno())
        try:
            mode = p.stat().st_mode & 0o777
        except OSError:
            mode = 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
