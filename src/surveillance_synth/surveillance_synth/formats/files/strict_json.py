"""JSON from outside, parsed strictly: no NaN or Infinity, no key twice, bounded integers.

Game, strategy, partition and counterexample files (CONTRACT §1 and §4) are read here.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any

from surveillance_synth.formats.errors import InputError, shown
from surveillance_synth.formats.files.reading import read_text


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise _TokenError(f"duplicate key {shown(key)} in an object")
            seen.add(key)
    return out


def _no_constant(token: str) -> Any:
    raise _TokenError(f"{token} is not a JSON number")


class _TokenError(ValueError):
    """A JSON token refused by a bound (carried out of :func:`json.loads`)."""


def parse_json(text: str, where: str, error: type[InputError] = InputError) -> Any:
    """Parse JSON text strictly: no NaN or Infinity, no key twice in an object.

    Integers are bounded by Python's 4 300 digits and nesting by its recursion guard.
    """
    try:
        data = json.loads(text, parse_constant=_no_constant, object_pairs_hook=_pairs)
    except json.JSONDecodeError as exc:
        raise error(
            f"{where}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except _TokenError as exc:
        raise error(f"{where}: {exc}") from None
    except RecursionError:
        raise error(f"{where}: JSON nested too deeply") from None
    except ValueError as exc:  # Python's own bound: integers of more than 4 300 digits
        digits = re.search(r"has (\d+) digits", str(exc))
        what = f"{digits.group(1)} digits" if digits else "too many digits"
        raise error(
            f"{where}: an integer of {what}, at most {sys.get_int_max_str_digits()}"
        ) from None
    return data


def load_json(path: Path | str, what: str, error: type[InputError] = InputError) -> Any:
    """Read and parse a JSON file (:func:`read_text`, then :func:`parse_json`)."""
    return parse_json(read_text(path, what, error), str(path), error)
