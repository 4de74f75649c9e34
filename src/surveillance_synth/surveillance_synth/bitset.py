"""Sets of small non-negative integers as Python ints (bit ``i`` set iff ``i`` is in).

Beliefs, blocks and visibility regions are such bitsets: union, intersection and
difference cost a few machine words, and ``int.bit_count`` is the size.
"""

from collections.abc import Iterable, Iterator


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
    """The elements of ``mask`` as a sorted list."""
    return list(members(mask))
