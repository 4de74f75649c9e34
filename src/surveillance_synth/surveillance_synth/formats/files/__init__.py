"""The suite's files as they come from outside: read bounded and strict, written atomically.

Every file the command line (CONTRACT §5) and the nodes read goes through here: game and
strategy files (JSON, CONTRACT §1 and §4), world files (YAML), partitions and
counterexamples. A file is hostile until checked, so reading is bounded before any
parsing starts:

- :mod:`.limits`: the bounds (file size, locations, line-of-sight work, YAML size and
  depth) and the environment settings that raise them;
- :mod:`.reading`: only regular files, at most :data:`~.limits.MAX_FILE_BYTES`
  (``SURVEILLANCE_MAX_FILE_MB`` raises it), UTF-8 strictly (a UTF-16 file or a binary one
  is refused with the byte offset);
- :mod:`.strict_json`: no NaN or Infinity, no key twice in one object, integers and
  nesting bounded;
- :mod:`.strict_yaml`: no aliases at all (a hand-written world never needs one, and
  "billion laughs" needs them), nesting and node count bounded, no duplicate keys; and
  where each character of a string came from, in any scalar style;
- :mod:`.writing`: a temporary file in the target's folder renamed over it, so a full
  disk or a signal leaves the old file or none, never a truncated one.

Each refusal is an :class:`~surveillance_synth.formats.errors.InputError` (or the subclass the
caller names) with one line that names the file and what was expected. The modules
import only :mod:`.limits` and :mod:`~surveillance_synth.formats.errors` of the suite (no
cycle), and only :mod:`.strict_yaml` imports PyYAML (slow to import; most commands read
no YAML).
"""
