"""What a program reads and what it writes, declared as data and checked before it runs.

Each verb of ``surveillance_synth`` and each program of ``surveillance_sim`` declares its
:class:`Files`: the arguments that name what it reads (:class:`Read`) and what it writes
(:class:`Written`: a file, a folder it writes known names into, or a new folder).
:func:`check_files` (called by :func:`surveillance_synth.cli.program.run` before the
program does any work) resolves every path, links followed (:func:`os.path.realpath`),
and refuses in one line (exit 2) an output that would land on something else:

- an output that is one of the inputs, or another output (``kstar --strategy-out X
  --counterexample-out X``);
- an output inside an input folder (``recover_bag BAG BAG/x.mcap``: a bag is a folder),
  or a folder output that would write where an input lies;
- a file output under a name a folder output writes (``regions -o
  P/region-a.strategy.json --proof-dir P``), or inside a new folder output;
- a file in an output folder, under a name the program writes there, that the program
  did not write itself: a user's ``summary.txt`` in ``report --out DIR``, a user's
  ``region-a.game.json`` in ``--proof-dir``.

The rule for an output folder: the program may replace there only a file that a program
of the suite wrote there and nobody changed since. After each run :func:`record_outputs`
keeps, in the folder's :data:`RECORD` (``.surveillance-outputs.json``), the SHA-256 of
every file written under the declared names; a later run compares. Files under other
names are never touched, so notes or a world beside the proofs stay. Why not "a new or
empty folder only": re-running ``report`` into the same folder, or ``regions --kstar``
into the same proof folder, is the everyday loop, and a rule that makes a user delete
the folder first teaches the ``rm -rf`` that loses files; a rule that replaces whatever
looks like ours cannot tell a hand-made ``region-a.game.json`` from one we wrote. The
record tells exactly: ours, and unchanged.
"""

from __future__ import annotations

import argparse
import contextlib
import enum
import fnmatch
import glob
import hashlib
import json
import os
from dataclasses import dataclass

from surveillance_synth.formats.errors import InputError

#: The record of what the programs wrote in an output folder (see the module's rule).
RECORD = ".surveillance-outputs.json"
RECORD_FORMAT = "surveillance-outputs/1"
_RECORD_MOST_BYTES = 64 << 20

#: The argparse destination under which a verb's :class:`Files` travels (``set_defaults``).
FILES_DEST = "declared_files"


class Kind(enum.Enum):
    """What an output is."""

    FILE = "file"
    FOLDER = "folder"  # a folder the program writes its ``names`` into (made if missing)
    NEW_FOLDER = "new folder"  # a folder that must not exist yet, made whole by the program


@dataclass(frozen=True)
class Read:
    """An input: argument ``dest``, known to the user as ``name`` (an option or a metavar).

    ``folder``: the input is a folder (a bag), every file in it is an input too;
    ``folder_of``: a file of this name given instead stands for its folder
    (``metadata.yaml`` for a bag).
    """

    dest: str
    name: str
    folder: bool = False
    folder_of: str | None = None


@dataclass(frozen=True)
class Written:
    """An output: argument ``dest``, known to the user as ``name``.

    ``names`` are the glob patterns, relative to a folder output, of what the program
    writes there (``frames/step_*.png``); ``must_exist`` refuses a folder not there yet.
    When the argument is not given and ``beside`` names an input, the output is that
    input's path with ``suffix`` appended (``BAG-report``).
    """

    dest: str
    name: str
    kind: Kind = Kind.FILE
    names: tuple[str, ...] = ()
    must_exist: bool = False
    beside: str | None = None
    suffix: str = ""


@dataclass(frozen=True)
class Files:
    """Everything a program reads and writes, by argument."""

    reads: tuple[Read, ...] = ()
    writes: tuple[Written, ...] = ()


@dataclass(frozen=True)
class _Place:
    """One path of a command: its role, as given, resolved, and whether it is a folder."""

    name: str
    given: str
    real: str
    folder: bool = False


def _place(name: str, given: str | os.PathLike[str]) -> _Place:
    path = os.fspath(given)
    if "\0" in path:
        raise InputError(f"{name}: a NUL character in the name")
    real = os.path.realpath(path)
    return _Place(name, path, real, os.path.isdir(real))


def _inside(child: str, parent: str) -> bool:
    """``child`` is ``parent`` or lies inside it (both resolved)."""
    return os.path.commonpath([child, parent]) == parent


def check_files(files: Files, args: argparse.Namespace) -> None:
    """Refuse, in one line, any output of ``args`` that would land on something else.

    Fills in the outputs' defaults (``beside``) in ``args`` first, so that the program
    writes exactly what was checked. The rules are the module's. Then makes the outputs'
    missing folders (:func:`make_folders`).
    """
    _fill_defaults(files, args)
    inputs = _inputs(files, args)
    outputs = [
        (w, _place(w.name, getattr(args, w.dest)))
        for w in files.writes
        if getattr(args, w.dest, None) is not None
    ]
    for i, (w, out) in enumerate(outputs):
        for inp in inputs:
            _check_against_input(w, out, inp)
        for v, other in outputs[:i]:
            _check_pair(w, out, v, other)
            _check_pair(v, other, w, out)
    for w, out in outputs:
        _check_usable(w, out)
        if w.kind is Kind.FOLDER and out.folder:
            _check_only_ours(w, out)
    make_folders(files, args)


def _fill_defaults(files: Files, args: argparse.Namespace) -> None:
    reads = {r.dest: r for r in files.reads}
    for w in files.writes:
        base = getattr(args, w.beside) if w.beside is not None else None
        if getattr(args, w.dest, None) is not None or base is None:
            continue
        read = reads.get(w.beside or "")
        path = _stands_for(read, os.fspath(base)) if read is not None else os.fspath(base)
        setattr(args, w.dest, path.rstrip("/") + w.suffix)


def _stands_for(read: Read, path: str) -> str:
    """The path ``read`` means by ``path``: the folder of a file named ``folder_of``."""
    if read.folder_of == os.path.basename(path) and os.path.isfile(path):
        return os.path.dirname(path) or "."
    return path


def _inputs(files: Files, args: argparse.Namespace) -> list[_Place]:
    """Every input path given, resolved; a folder input's files each an input too."""
    out: list[_Place] = []
    for r in files.reads:
        given = getattr(args, r.dest, None)
        if given is None:
            continue
        inp = _place(r.name, _stands_for(r, os.fspath(given)))
        if not os.path.lexists(inp.given):
            continue  # nothing there to land on (a partition's name, a missing file)
        out.append(_Place(inp.name, inp.given, inp.real, r.folder and inp.folder))
        if r.folder and inp.folder:
            with contextlib.suppress(OSError), os.scandir(inp.real) as entries:
                out += [_place(r.name, e.path) for e in entries]
    return out


def _check_usable(w: Written, out: _Place) -> None:
    """The output can be written where it is (before any work): one line if not."""
    if w.kind is Kind.FILE:
        _check_file(w.name, out)
        return
    name, given = w.name, out.given
    if w.kind is Kind.NEW_FOLDER:
        if os.path.lexists(given):
            raise InputError(f"{name}: {given} exists already (give another {name})")
        _check_folder_writable(name, os.path.dirname(out.real))
        return
    if os.path.lexists(given) and not out.folder:
        raise InputError(f"{name}: {given} is not a folder")
    if not os.path.lexists(given):
        if w.must_exist:
            raise InputError(f"{name}: {given} is not a folder")
        _check_folder_writable(name, os.path.dirname(out.real), given)  # made when written
        return
    _check_folder_writable(name, out.real, given)
    for pattern in w.names:
        for part in _parents(pattern):
            sub = os.path.join(out.real, part)
            if os.path.lexists(sub) and not os.path.isdir(sub):
                raise InputError(f"{name}: {os.path.join(given, part)} is not a folder")


def _parents(pattern: str) -> list[str]:
    """The folders on the way to ``pattern`` (``frames`` of ``frames/step_*.png``)."""
    parts = pattern.split("/")[:-1]
    return ["/".join(parts[: i + 1]) for i in range(len(parts))]


def _check_folder_writable(name: str, folder: str, given: str | None = None) -> None:
    """``folder`` is a writable folder, or can be made: its nearest existing parent is one.

    Missing folders on the way are made by :func:`make_folders` once every check passed.
    """
    shown_as = given if given is not None else folder
    there = folder
    while not os.path.lexists(there):
        there = os.path.dirname(there)
    if not os.path.isdir(there):
        raise InputError(f"{name}: {there} is not a folder (on the way to {shown_as})")
    if not os.access(there, os.W_OK | os.X_OK):
        raise InputError(f"{name}: the folder {there} is not writable")


def make_folders(files: Files, args: argparse.Namespace) -> None:
    """Make the missing folders of the outputs (:func:`check_files` checked they can be).

    The folders on the way to each output: a file's folder and its parents, a folder
    output's or a new folder's parents. The program makes an output folder itself when
    it writes (so a refused input leaves no new folder named by ``--out``).
    """
    for w in files.writes:
        given = getattr(args, w.dest, None)
        if given is None:
            continue
        folder = os.path.dirname(os.path.realpath(os.fspath(given)))
        try:
            os.makedirs(folder, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{w.name}: cannot make the folder {folder}: {exc.strerror}") from None


def _check_file(name: str, out: _Place) -> None:
    """A file output: a file name, not a folder, a dangling link or a special file."""
    given = out.given
    if not os.path.basename(given) or out.folder:
        raise InputError(f"{name}: {given} is a folder, expected a file name")
    if os.path.islink(given) and not os.path.exists(given):
        raise InputError(f"{name}: {given} is a symbolic link to nothing")
    if os.path.exists(out.real) and not os.path.isfile(out.real):
        raise InputError(f"{name}: {given} is not a regular file")
    _check_folder_writable(name, os.path.dirname(out.real))


def _check_against_input(w: Written, out: _Place, inp: _Place) -> None:
    """``out`` is not ``inp``, not inside the input folder ``inp``, and writes nothing onto it."""
    if out.real == inp.real and not inp.folder:
        raise InputError(
            f"{w.name}: {out.given} is one of this command's inputs ({inp.name} "
            f"{inp.given}); expected a new file or another output"
        )
    if inp.folder and _inside(out.real, inp.real):
        where = "is the input folder" if out.real == inp.real else "is inside the input folder"
        raise InputError(
            f"{w.name}: {out.given} {where} {inp.given} ({inp.name}); expected a path outside it"
        )
    if w.kind is Kind.FOLDER and _inside(inp.real, out.real):
        pattern = _written_as(w, os.path.relpath(inp.real, out.real))
        if pattern is not None:
            raise InputError(
                f"{w.name}: {out.given} would write {pattern} there, where the input "
                f"{inp.given} ({inp.name}) is; expected another folder"
            )


def _written_as(w: Written, rel: str) -> str | None:
    """The pattern of ``w`` under which the path ``rel`` (relative to it) is written to."""
    parts = rel.split(os.sep)
    for pattern in w.names:
        steps = pattern.split("/")
        if all(fnmatch.fnmatchcase(p, s) for p, s in zip(parts, steps, strict=False)):
            return pattern
    return None


def _check_pair(w: Written, out: _Place, v: Written, other: _Place) -> None:
    """The output ``out`` of ``w`` does not land on ``other`` (of ``v``) or inside it."""
    if out.real == other.real:
        raise InputError(f"{w.name}: {out.given} is also {v.name}; expected another path")
    if v.kind is Kind.FILE or not _inside(out.real, other.real):
        return
    if v.kind is Kind.NEW_FOLDER:
        raise InputError(
            f"{w.name}: {out.given} is inside {v.name} {other.given}, a new folder; "
            "expected a path outside it"
        )
    pattern = _written_as(v, os.path.relpath(out.real, other.real))
    if pattern is not None:
        raise InputError(
            f"{w.name}: {out.given} is a name {v.name} writes ({pattern}); "
            f"expected another name or a folder outside {other.given}"
        )


def _check_only_ours(w: Written, out: _Place) -> None:
    """Every file already under the names ``w`` writes is one a program wrote, unchanged."""
    record = _read_record(out.real)
    for rel in _matches(w, out.real):
        if not _ours(os.path.join(out.real, rel), rel, record):
            raise InputError(
                f"{w.name}: {os.path.join(out.given, rel)} is there already and this command "
                f"did not write it (or it changed since, see {RECORD}); move it, or give "
                "a new or empty folder"
            )


def _matches(w: Written, folder: str) -> list[str]:
    """What lies in ``folder`` under the names ``w`` writes, relative to it, sorted."""
    found: set[str] = set()
    for pattern in w.names:
        found.update(glob.glob(pattern, root_dir=folder))
    return sorted(found)


def _ours(path: str, rel: str, record: dict[str, str]) -> bool:
    if os.path.islink(path) or not os.path.isfile(path):
        return False
    return record.get(rel) == _digest(path)


def _digest(path: str) -> str | None:
    try:
        with open(path, "rb") as stream:
            return hashlib.file_digest(stream, "sha256").hexdigest()
    except OSError:
        return None


def _read_record(folder: str) -> dict[str, str]:
    """The folder's record (name -> SHA-256); empty when missing or not one."""
    from surveillance_synth.formats.files.reading import read_text
    from surveillance_synth.formats.files.strict_json import parse_json

    path = os.path.join(folder, RECORD)
    if not os.path.isfile(path):
        return {}
    try:
        text = read_text(path, "record of outputs", limit=_RECORD_MOST_BYTES)
        data = parse_json(text, path)
    except InputError:
        return {}
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, dict) or data.get("format") != RECORD_FORMAT:
        return {}
    return {k: v for k, v in files.items() if isinstance(k, str) and isinstance(v, str)}


def record_outputs(files: Files, args: argparse.Namespace) -> None:
    """Record, in each output folder, the digest of every file now under its names.

    After :func:`check_files` passed, every such file is one the program wrote now or
    one recorded earlier. A folder that cannot be written keeps its old record.
    """
    from surveillance_synth.formats.files.writing import write_atomic

    for w in files.writes:
        given = getattr(args, w.dest, None)
        if w.kind is not Kind.FOLDER or given is None or not os.path.isdir(given):
            continue
        folder = os.path.realpath(given)
        old = _read_record(folder)
        kept = {
            k: v
            for k, v in old.items()
            if not os.path.isabs(k)
            and ".." not in k.split("/")
            and os.path.lexists(os.path.join(folder, k))
        }
        new = {
            rel: digest
            for rel in _matches(w, folder)
            if not os.path.islink(path := os.path.join(folder, rel))
            and os.path.isfile(path)
            and (digest := _digest(path)) is not None
        }
        merged = dict(sorted({**kept, **new}.items()))
        if merged == old or not merged:
            continue
        text = json.dumps({"format": RECORD_FORMAT, "files": merged}, indent=1) + "\n"
        with contextlib.suppress(OSError):
            write_atomic(os.path.join(folder, RECORD), text)
