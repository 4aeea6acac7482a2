"""Compiled kernels: ``@kernel`` (njit, cache=True) functions over float64 arrays/scalars."""
