"""The array type aliases of the package (one definition, imported everywhere)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: A float64 array (shapes are given in comments on the hot path, e.g. ``# (6, n)``).
FloatArray = NDArray[np.float64]
#: An int64 index array.
IntArray = NDArray[np.int64]
#: A boolean mask.
BoolArray = NDArray[np.bool_]
