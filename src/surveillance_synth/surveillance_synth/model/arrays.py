"""The numpy array types of the core, named once for every module.

``Mask`` is a set as one boolean per node or state, ``Ints`` an array of int64 numbers
(ranks, counts, CSR pointers, state keys), ``Index`` node or state numbers that are
int32 where the explorer numbers states compactly and int64 elsewhere, ``Words`` sets
as rows of 64-bit words (the antichain engine's beliefs, compiled).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

Mask = npt.NDArray[np.bool_]
Ints = npt.NDArray[np.int64]
Index = npt.NDArray[np.integer[Any]]
Words = npt.NDArray[np.uint64]
