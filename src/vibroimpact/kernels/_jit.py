"""The decorators every compiled kernel uses.

``cache=True`` so a second process loads machine code from disk instead of compiling;
``fastmath`` off because event location relies on IEEE semantics; ``error_model="numpy"``
so a division by zero yields inf/nan (turned into a status code) instead of raising.
``inline_kernel`` is for the small hot helpers called inside the driver loops: inlined at
Numba-IR level, their array arguments cost no reference-count traffic per call.
"""

from numba import njit

kernel = njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
inline_kernel = njit(cache=True, fastmath=False, nogil=True, error_model="numpy", inline="always")
