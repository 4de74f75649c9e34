"""The bounds on what comes from outside, and the environment settings that raise them.

Every bound has a default here; an environment variable (or the command line's option,
which sets it) raises it. A setting that is not a positive finite number is ignored.
"""

from __future__ import annotations

import math
import os

from surveillance_synth.formats.errors import InputError

#: Largest file read (bytes); ``SURVEILLANCE_MAX_FILE_MB`` in the environment overrides it.
MAX_FILE_BYTES = 256 * 2**20
#: Largest value any bound may be raised to (a setting beyond it is this).
MAX_SETTING = 2**40

#: Most locations of a side of a game, or cells of a world's map; line of sight alone
#: costs |L|^2 bits. ``SURVEILLANCE_MAX_LOCATIONS`` in the environment overrides it.
MAX_LOCATIONS = 40_000
#: Most work line of sight may take for a world: free cells x cells in range x path
#: length, about 10 s here (a 70x70 open map with unlimited range; 100x100 would take
#: a minute). ``SURVEILLANCE_MAX_SIGHT_WORK`` raises it.
MAX_SIGHT_WORK = 2_000_000_000
#: Largest world file (YAML is parsed in pure Python, about 1 MB a second).
MAX_WORLD_BYTES = 2 * 2**20
#: Most YAML nodes a world file may hold (a map is one; legends and partitions a few).
MAX_YAML_NODES = 20_000
#: Deepest nesting of a YAML document (a world file needs 4 levels).
MAX_YAML_DEPTH = 32


def _setting(name: str, default: int, scale: int = 1) -> int:
    """An integer bound from the environment: a positive finite number, else the default."""
    raw = os.environ.get(name, "")
    try:
        value = float(raw) * scale if raw else float(default)
    except ValueError:
        return default
    if not math.isfinite(value) or value <= 0:
        return default
    return max(1, min(int(value), MAX_SETTING))


def max_file_bytes() -> int:
    """The size bound in force: :data:`MAX_FILE_BYTES` or ``SURVEILLANCE_MAX_FILE_MB``."""
    return _setting("SURVEILLANCE_MAX_FILE_MB", MAX_FILE_BYTES, 2**20)


def max_sight_work() -> int:
    """The bound in force on line-of-sight work (:data:`MAX_SIGHT_WORK`, or the env)."""
    return _setting("SURVEILLANCE_MAX_SIGHT_WORK", MAX_SIGHT_WORK)


def max_locations() -> int:
    """The location bound in force: :data:`MAX_LOCATIONS` or ``SURVEILLANCE_MAX_LOCATIONS``."""
    return _setting("SURVEILLANCE_MAX_LOCATIONS", MAX_LOCATIONS)


def check_locations(count: int, what: str, error: type[InputError] = InputError) -> None:
    """Refuse ``count`` locations beyond :func:`max_locations` (one line naming ``what``)."""
    limit = max_locations()
    if count > limit:
        raise error(
            f"{what}: {count} locations, at most {limit} "
            "(--max-locations or SURVEILLANCE_MAX_LOCATIONS raises the bound)"
        )
