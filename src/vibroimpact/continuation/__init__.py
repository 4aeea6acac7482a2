"""Continuation of periodic orbits of the impacting beam in one scene parameter.

``continuation(scene, "forcing.omega", start, stop, period=1)`` follows the p-period orbit
found at ``start`` (from ``state``, else a brute-force run) by pseudo-arclength continuation
of its multi-segment shooting system (``engine.orbits``: a fixed impact sequence), around
folds, with the multipliers of every point, and locates folds, period doublings,
Neimark-Sacker points and grazings (the branch ends at a grazing or on leaving
[start, stop]); ``switch_branch(ds)`` follows the doubled orbit from a located period
doubling (``switch.py``).  Files: ``vibroimpact continue CONT.toml -o BRANCH.nc`` (``spec.py`` says
what a CONT.toml holds); the Dataset: ``dataset.py``.
"""

from __future__ import annotations

import xarray as xr

from ..scene import Scene
from .branch import KINDS, Branch, follow
from .dataset import KIND, branch_dataset, write_branch
from .spec import (CONTINUATION_KEYS, SWITCH_KINDS, ContinuationSpec, continuation_from_dict,
                   continuation_spec, load_continuation)
from .switch import spec_of_branch, switch_branch

__all__ = ["continuation", "run_continuation", "load_continuation", "continuation_from_dict",
           "continuation_spec", "ContinuationSpec", "branch_dataset", "write_branch", "follow",
           "Branch", "KINDS", "KIND", "CONTINUATION_KEYS", "switch_branch", "spec_of_branch",
           "SWITCH_KINDS"]


def run_continuation(spec: ContinuationSpec) -> xr.Dataset:
    """Follow the spec's branch and return its Dataset."""
    return branch_dataset(spec, follow(spec))


def continuation(scene: Scene, parameter: str, start: float, stop: float, *, period: int = 1,
                 state=None, step: float | None = None, max_points: int | None = None
                 ) -> xr.Dataset:
    """The branch of p-period orbits of ``scene`` as ``parameter`` (a dotted scene path) goes
    from ``start`` towards ``stop`` (the Dataset of ``vibroimpact continue``).  ``state``:
    (eta, deta) on the orbit at ``start`` (scene modes), default a brute-force run; ``step``:
    the first arclength step (default |stop - start| / 50); ``max_points`` (default 400).
    Bad values are one-line ``ValueError``s naming the field, as in a CONT.toml."""
    table = {"parameter": parameter, "start": start, "stop": stop, "period": period}
    if state is not None:
        table["state"] = [[float(v) for v in row] for row in state]
    if step is not None:
        table["step"] = step
    if max_points is not None:
        table["max_points"] = max_points
    return run_continuation(continuation_spec(scene, **table))
