"""The sweep kinds, decided once: the file's ``kind`` picks one entry of :data:`SWEEP_KINDS`,
and everything that differs between kinds (parsing, planning, the worker's computation, the
Dataset) goes through that entry."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from .. import scene as _sc
from .bifurcation import parse_bifurcation
from .cases import compute_cases, warm_cases
from .datasets import bifurcation_dataset, timing_dataset
from .planning import Chunk, plan_bifurcation, plan_timing
from .points import compute_points, warm_kernels
from .spec import SCENE_TABLES, SweepSpec, base_scene, check_top_keys, fail
from .timing import parse_timing


@dataclass(frozen=True)
class Kind:
    """What one sweep kind does at each stage of a sweep."""

    parse: Callable     # ([sweep] table, base scene, text, source) -> its SweepSpec subclass
    plan: Callable      # (spec, workers, todo mask or None) -> [Chunk]
    compute: Callable   # (spec, n_modes, chunk pieces) -> per-point arrays, in a worker
    dataset: Callable   # (spec, {chunk id: arrays}) -> xarray.Dataset
    warm: Callable | None = None
    """Compile the kernels in the parent before workers start (None: the workers do it)."""
    streams: bool = False
    """Its output file is written chunk by chunk and is its own checkpoint (``sweep/stream.py``);
    otherwise the chunks are checkpointed in ``OUT.nc.parts`` and the file written at the end."""


SWEEP_KINDS = {
    "bifurcation": Kind(parse_bifurcation, plan_bifurcation, compute_points, bifurcation_dataset,
                        warm=warm_kernels, streams=True),
    "timing": Kind(parse_timing, plan_timing, compute_cases, timing_dataset, warm=warm_cases),
}
KINDS = tuple(SWEEP_KINDS)


def sweep_from_dict(data: Mapping[str, Any], *, text: str = "", source: str = "<sweep>",
                    base_dir: str = ".") -> SweepSpec:
    """Validate a parsed sweep file (``text`` is kept for provenance and the fingerprint).

    Every problem is a ``ValueError`` whose message names the field (``sweep.num``,
    ``sweep.grid.parameter``, ``forcing.omega``, ...).  Every point's scene is built and
    validated here, so a bad value fails before any work starts.
    """
    check_top_keys(data, ("scene", "kind", "sweep", *SCENE_TABLES))
    kind = data.get("kind", "bifurcation")
    if kind not in KINDS:
        raise fail("kind", kind, f"unknown sweep kind{_sc._suggest(str(kind), KINDS)} "
                   f"(allowed: {', '.join(KINDS)})")
    base = base_scene(data, base_dir)
    table = data.get("sweep")
    if not isinstance(table, Mapping):
        raise ValueError("sweep: missing [sweep] table (parameter, start/stop/num or values, ...)"
                         if table is None else f"sweep = {table!r}: must be a table")
    return SWEEP_KINDS[kind].parse(table, base, text, source)


def load_sweep(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and validate a sweep file; errors are ``ValueError`` starting with the file name."""
    name = os.fspath(path)
    text, data = _sc._read_toml(path, "sweep")
    base_dir = os.path.dirname(os.path.abspath(name))
    try:
        return sweep_from_dict(data, text=text, source=name, base_dir=base_dir)
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None


def plan_chunks(spec: SweepSpec, workers: int = 1, todo=None) -> list[Chunk]:
    """Chunks of work for ``workers`` workers (``todo``: mask of the points left to compute).
    Which points a chunk holds never changes what they compute: results do not depend on it."""
    return SWEEP_KINDS[spec.kind].plan(spec, workers, todo)
