"""The command line of CONTRACT §5: ``python -m surveillance_synth VERB ...``.

User mistakes (bad files, bad specs) end with one line on standard error naming the
problem and exit status 2; they never show a traceback.
"""

import argparse
import logging
import sys
from collections.abc import Sequence

from surveillance_synth import __version__

log = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``surveillance_synth`` and its verbs."""
    parser = argparse.ArgumentParser(
        prog="surveillance_synth",
        description=(
            "Synthesize surveillance strategies by belief abstraction and "
            "counterexample-guided refinement (Bharadwaj, Dimitrova, Topcu)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log more (-vv: debug)")
    parser.add_subparsers(dest="verb", metavar="VERB")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if args.verb is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    return EXIT_OK
