"""A program of the suite: what a command is, and the rules every one is run by (CONTRACT §5).

A :class:`Program` names its arguments (``add_arguments``, as ros2cli's verbs do) and
what it runs; :func:`run` does the rest the same way for ``surveillance_synth``,
``report``, ``recover_bag`` and ``simulate``:

- argparse errors are one line and exit status 2 (:data:`exit_status.BAD_INPUT`);
- an :class:`~surveillance_synth.formats.errors.InputError` (or one of the program's own
  input errors) is one line on standard error naming the file, field or token, exit 2;
- Ctrl-C is one line and exit 130; a closed pipe on standard output ends as a pipe would;
  an ``OSError`` is one line naming the file; never a traceback for input;
- everything a program prints on standard error goes through :func:`say`, so control
  characters in paths and labels are escaped (:func:`~surveillance_synth.formats.errors.one_line`);
- before the program runs, the files it declares (:class:`~.files.Files`: its own, or
  its verb's, set as the parser default :data:`~.files.FILES_DEST`) are checked by
  :func:`~.files.check_files`: no output lands on an input, on another output, or on a
  file in an output folder that the program did not write (one line, exit 2).

This module imports only the standard library, the error types and :mod:`.files`: a program's heavy
imports happen when it runs, so ``--help`` is quick.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NoReturn

from surveillance_msgs_py import exit_status
from surveillance_synth.cli.files import FILES_DEST, Files, check_files, record_outputs
from surveillance_synth.errors import LimitReached
from surveillance_synth.formats.errors import InputError, one_line


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2) and escaped control characters."""

    def error(self, message: str) -> NoReturn:
        """Exit with status 2 and the one line ``PROG: error: MESSAGE``."""
        self.exit(exit_status.BAD_INPUT, f"{self.prog}: error: {one_line(message)}\n")


@dataclass(frozen=True)
class Program:
    """A command: its name, what ``--help`` says, its arguments and what it runs.

    ``run`` returns the exit status; ``input_errors`` are exception types besides
    :class:`InputError` whose message is a one-line answer to bad input (exit 2);
    ``log_level`` is what is logged without ``-v`` (each ``-v`` one level more);
    ``files`` are the arguments naming what it reads and writes (a verb's own, set as
    the parser default ``FILES_DEST``, take their place).
    """

    prog: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    input_errors: tuple[type[Exception], ...] = field(default=())
    log_level: int = logging.WARNING
    files: Files = field(default_factory=Files)


def say(prog: str, text: str) -> None:
    """One line on standard error, ``prog: text``, whatever the text holds."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        print(f"{prog}: {one_line(text)}", file=sys.stderr, flush=True)


def build_parser(program: Program) -> argparse.ArgumentParser:
    """The argument parser of ``program``."""
    parser = OneLineParser(prog=program.prog, description=program.description)
    program.add_arguments(parser)
    return parser


def run(program: Program, argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run ``program``; return its exit status (see the module's rules)."""
    for stream in (sys.stdout, sys.stderr):  # a path or label no encoding can print
        with contextlib.suppress(AttributeError, ValueError):
            stream.reconfigure(errors="backslashreplace")  # type: ignore[union-attr]
    if sys.stdout is None:  # started with standard output closed
        say(program.prog, "error: standard output is closed")
        return exit_status.BAD_INPUT
    args = build_parser(program).parse_args(argv)
    logging.basicConfig(
        level=max(program.log_level - 10 * (getattr(args, "verbose", 0) or 0), logging.DEBUG),
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    from surveillance_synth.formats.files import reading

    reading.forget_reads()
    input_errors: tuple[type[Exception], ...] = (InputError, *program.input_errors)
    files: Files = getattr(args, FILES_DEST, program.files)
    try:
        check_files(files, args)
        try:
            status = program.run(args)
        finally:
            record_outputs(files, args)
        sys.stdout.flush()  # a full disk or a closed pipe shows here, not at exit
        return status
    except input_errors as exc:
        say(program.prog, f"error: {exc}")
        return exit_status.BAD_INPUT
    except LimitReached as exc:  # a limit outside a solver's own answer (loading a game)
        say(program.prog, str(exc))
        return exit_status.LIMIT
    except KeyboardInterrupt:
        say(program.prog, "interrupted")
        return exit_status.INTERRUPTED
    except BrokenPipeError:
        # the reader of standard output went away (``| head``): stop as a pipe would
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return exit_status.signalled(signal.SIGPIPE)
    except OSError as exc:
        where = exc.filename if exc.filename is not None else "standard output"
        say(program.prog, f"error: {where}: {exc.strerror or exc}")
        return exit_status.BAD_INPUT
