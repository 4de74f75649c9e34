"""Sets of small non-negative integers as Python ints (bit ``i`` set iff ``i`` is in).

Beliefs, blocks and visibility regions are such bitsets: union, intersection and
difference cost a few machine words, and ``int.bit_count`` is the size.
"""

from collections.abc import Iterable, Iterator

import numpy as np


def from_iter(items: Iterable[int]) -> int:
    """The bitset of ``items``."""
    mask = 0
    for i in items:
        mask |= 1 << i
    return mask


def members(mask: int) -> Iterator[int]:
    """The elements of ``mask`` in increasing order."""
    while mask:
        low = mask & -mask
        yield low.bit_length() - 1
        mask ^= low


def to_list(mask: int) -> list[int]:
    """The elements of ``mask`` as a sorted list (by bytes for a large, dense mask)."""
    size = mask.bit_length()
    if size <= 256 or mask.bit_count() < 16:
        return list(members(mask))
    raw = np.frombuffer(mask.to_bytes((size + 7) // 8, "little"), dtype=np.uint8)
    found: list[int] = np.flatnonzero(np.unpackbits(raw, bitorder="little")).tolist()
    return found
