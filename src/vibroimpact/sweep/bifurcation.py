"""Bifurcation sweeps: their spec (one or two scene parameters, continuation, the periods
simulated and recorded) and the scene of each point of the grid."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

from .. import scene as _sc
import numpy as np

from ..scene import Scene, trusted_values_builder, with_value
from .spec import (MAX_POINTS, MAX_RECORD, Axis, SweepSpec, axis_names, check_keys, fail,
                   parse_axis, parse_chunks)

CONTINUATIONS = ("none", "up", "down", "both")
SWEEP_KEYS = ("parameter", "start", "stop", "num", "values", "continuation",
              "transient_periods", "record_periods", "max_period", "tolerance", "chunks", "grid",
              "stability")
GRID_KEYS = ("parameter", "start", "stop", "num", "values")


@dataclass(frozen=True)
class BifurcationSpec(SweepSpec):
    """A bifurcation sweep: axes (parameter[, grid parameter]) and the sampling settings."""

    kind: ClassVar[str] = "bifurcation"
    continuation: str = "none"
    transient_periods: int = 200
    record_periods: int = 50
    max_period: int = 32
    tolerance: float = 1e-6
    stability: bool = True

    @property
    def directions(self) -> tuple[str, ...]:
        c = self.continuation
        return ("up", "down") if c == "both" else (c,)

    @property
    def shape(self) -> tuple[int, ...]:
        """Point grid: (directions, n1, n2)."""
        n2 = len(self.axes[1].values) if len(self.axes) > 1 else 1
        return (len(self.directions), len(self.axes[0].values), n2)

    @property
    def n_modes_max(self) -> int:
        for axis in self.axes:
            if axis.path == "beam.modes":
                return max(int(v) for v in axis.values)
        return self.base.beam.modes


def parse_bifurcation(table: Mapping, base: Scene, text: str, source: str) -> BifurcationSpec:
    """Validate the ``[sweep]`` table of a bifurcation sweep (and every point's scene)."""
    check_keys(table, SWEEP_KEYS, "sweep")
    path1, values1 = parse_axis(table, "sweep")
    paths, valuess = [path1], [values1]
    if "grid" in table:
        grid = table["grid"]
        if not isinstance(grid, Mapping):
            raise fail("sweep.grid", grid, "must be a table ([sweep.grid] with parameter and values)")
        check_keys(grid, GRID_KEYS, "sweep.grid")
        path2, values2 = parse_axis(grid, "sweep.grid")
        if path2 == path1:
            raise fail("sweep.grid.parameter", path2, "must differ from sweep.parameter")
        paths.append(path2)
        valuess.append(values2)
    if len(valuess) > 1 and len(valuess[0]) * len(valuess[1]) > MAX_POINTS:
        given = "values" if "values" in table["grid"] else "num"
        raise fail(f"sweep.grid.{given}", len(valuess[1]) if given == "num" else valuess[1],
                   f"the grid has {len(valuess[0])} x {len(valuess[1])} = "
                   f"{len(valuess[0]) * len(valuess[1])} points, more than {MAX_POINTS}")
    names = axis_names(paths)
    axes = tuple(Axis(p, n, v) for p, n, v in zip(paths, names, valuess))
    cont = _sc._choice("sweep.continuation", table.get("continuation", "none"), CONTINUATIONS)
    tr = _sc._integer("sweep.transient_periods", table.get("transient_periods", 200), lo=0,
                      hi=MAX_RECORD * 100)
    rec = _sc._integer("sweep.record_periods", table.get("record_periods", 50), lo=1, hi=MAX_RECORD)
    maxp = _sc._integer("sweep.max_period", table.get("max_period", 32), lo=1, hi=MAX_RECORD,
                        why="orbits longer than record_periods // 2 cannot be detected")
    tol = _sc._number("sweep.tolerance", table.get("tolerance", 1e-6), lo=0.0, hi=1.0, lo_open=True)
    stability = _sc._flag("sweep.stability", table.get("stability", True))
    chunks = parse_chunks(table)
    spec = BifurcationSpec(base=base, text=text, source=source, axes=axes, chunks=chunks,
                           continuation=cont, transient_periods=tr, record_periods=rec,
                           max_period=maxp, tolerance=tol, stability=stability)
    return _check_points(spec, table)


def _check_points(spec: BifurcationSpec, table: Mapping) -> BifurcationSpec:
    """Every point's scene is valid, checked once per axis value, not once per point.

    Each value is checked on the base scene (its cleaned value is what the points get).  That
    settles every point when at most one axis is outside ``scene.FREE_FIELDS`` (the validity
    of a free field's value never depends on another field); two coupled axes (e.g.
    ``beam.modes`` x ``obstacle.x``) are checked point by point.  Returns the spec with the
    cleaned axis values."""
    axes = []
    for axis, where in zip(spec.axes, ("sweep", "sweep.grid")):
        given = "values" in (table.get("grid", {}) if where == "sweep.grid" else table)
        table_name, key = axis.path.split(".")
        cleaned = []
        for i, v in enumerate(axis.values):
            label = (f"{where}.values[{i}]" if given else
                     f"{where}.start/stop/num (its value number {i + 1} of {len(axis.values)})")
            try:
                scene = with_value(spec.base, axis.path, v)
            except ValueError as err:
                raise ValueError(f"{label}: {err}") from None
            cleaned.append(getattr(getattr(scene, table_name), key))
            if scene.forcing.omega <= 0.0:
                raise fail("forcing.omega", scene.forcing.omega,
                           "must be > 0 in a bifurcation sweep (samples are taken every forcing "
                           f"period 2 pi/omega; {label})")
        axes.append(dataclasses.replace(axis, values=tuple(cleaned)))
    spec = dataclasses.replace(spec, axes=tuple(axes))
    coupled = [a for a in spec.axes if a.path not in _sc.FREE_FIELDS]
    if len(coupled) > 1:
        _, n1, n2 = spec.shape
        for j in range(n2):
            for i in range(n1):
                try:
                    with_value(with_value(spec.base, spec.axes[0].path, spec.axes[0].values[i]),
                               spec.axes[1].path, spec.axes[1].values[j])
                except ValueError as err:
                    raise ValueError(f"sweep point {_point_label(spec, i, j)}: {err}") from None
    return spec


def _point_label(spec: BifurcationSpec, i: int, j: int) -> str:
    parts = [f"{spec.axes[0].path} = {spec.axes[0].values[i]!r}"]
    if len(spec.axes) > 1:
        parts.append(f"{spec.axes[1].path} = {spec.axes[1].values[j]!r}")
    return ", ".join(parts)


def unflat(spec: BifurcationSpec, pid: int) -> tuple[int, int, int]:
    """(direction, i, j) of flat point ``pid`` = (direction * n2 + j) * n1 + i."""
    nd, n1, n2 = spec.shape
    d, rest = divmod(pid, n1 * n2)
    j, i = divmod(rest, n1)
    return d, i, j


def point_scene(spec: BifurcationSpec, pid: int) -> Scene:
    """Scene of flat point ``pid`` = (direction * n2 + j) * n1 + i of a bifurcation sweep
    (its values were validated with the spec: built without validating again)."""
    return point_scenes(spec)(pid)


def point_scenes(spec: BifurcationSpec):
    """``point_scene(spec, pid)`` as a function of ``pid``, for the many points of a chunk:
    the grid's layout and the axes' tables are read once."""
    _, n1, n2 = spec.shape
    build = trusted_values_builder(spec.base, tuple(axis.path for axis in spec.axes))
    first = spec.axes[0].values
    if len(spec.axes) == 1:
        return lambda pid: build((first[pid % n1],))
    second = spec.axes[1].values

    def scene(pid: int) -> Scene:
        j, i = divmod(pid % (n1 * n2), n1)
        return build((first[i], second[j]))

    return scene


def point_modes(spec: BifurcationSpec, pid: int) -> int:
    for axis, idx in zip(spec.axes, unflat(spec, pid)[1:]):
        if axis.path == "beam.modes":
            return int(axis.values[idx])
    return spec.base.beam.modes


def _axis_grid(spec: BifurcationSpec, path: str, default: float) -> np.ndarray:
    """The value of scene field ``path`` at every flat point id (float64)."""
    nd, n1, n2 = spec.shape
    grid = np.full((nd, n2, n1), float(default))
    for k, axis in enumerate(spec.axes):
        if axis.path == path:
            values = np.asarray(axis.values, dtype=np.float64)
            grid[...] = values[None, None, :] if k == 0 else values[None, :, None]
    return grid.ravel()


def point_costs(spec: BifurcationSpec) -> np.ndarray:
    """Expected relative cost of every point, by flat id (only balances chunks; results never
    depend on it): simulated time x forcing period (impacts per unit time grow with it) x modes."""
    period = 2.0 * math.pi / _axis_grid(spec, "forcing.omega", spec.base.forcing.omega)
    modes = _axis_grid(spec, "beam.modes", spec.base.beam.modes)
    return (spec.transient_periods + spec.record_periods) * period * period * modes
