"""What every sweep file has, whatever its kind: the base scene, the axes, the chunking, and
the validation helpers the kinds' parsers share (messages name the field, as the scene's do).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import scene as _sc
from ..kernels import status as st
from ..scene import Scene, scene_from_dict, with_value

ERROR = -1
"""Status code of a point whose simulation raised a Python exception."""
NOT_RUN = -3
"""Status code of a point not computed yet: what a streamed sweep file holds for the points of
a run that was stopped before them (``--resume`` computes exactly these)."""
STATUS_NAMES = {NOT_RUN: "not_run", ERROR: "error", **st.NAMES}
"""Every status code a sweep dataset can hold (kernel codes plus ``error``)."""

SCENE_TABLES = _sc.TABLES
MAX_POINTS = 10_000_000
MAX_RECORD = 100_000


@dataclass(frozen=True)
class Axis:
    """One swept parameter: dotted ``path``, dimension ``name`` and its ``values``."""

    path: str
    name: str
    values: tuple

    @property
    def numeric(self) -> bool:
        return all(not isinstance(v, str) for v in self.values)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the base scene, the axes and the chunking.

    Each kind is a subclass (``BifurcationSpec``, ``TimingSpec``) that adds its settings and
    its point grid ``shape``; ``kind`` is the subclass's name for it.
    """

    kind: ClassVar[str]
    base: Scene
    text: str
    source: str
    axes: tuple[Axis, ...]
    chunks: int | None = None

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))


def fail(field_name, value, rule):
    return _sc._fail(field_name, value, rule)


def check_keys(table: Mapping, allowed: tuple[str, ...], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ValueError(f"{where}.{_sc._name(key)}: unknown key{_sc._suggest(key, allowed)} "
                             f"(allowed: {', '.join(allowed)})")


def check_top_keys(data: Mapping, allowed: tuple[str, ...]) -> None:
    if not isinstance(data, Mapping):
        raise ValueError("sweep file: must be a TOML table")
    for key in data:
        if key not in allowed:
            raise ValueError(f"{_sc._name(key)}: unknown key or table{_sc._suggest(key, allowed)} "
                             f"(allowed: {', '.join(allowed)})")


def parse_chunks(table: Mapping) -> int | None:
    chunks = table.get("chunks")
    if chunks is not None:
        chunks = _sc._integer("sweep.chunks", chunks, lo=1)
    return chunks


def base_scene(data: Mapping, base_dir: str) -> Scene:
    """The base scene: a scene file (``scene = "file.toml"``) or inline scene tables."""
    inline = {k: v for k, v in data.items() if k in SCENE_TABLES}
    if "scene" in data:
        ref = data["scene"]
        if inline:
            raise ValueError(f"scene and [{next(iter(inline))}] cannot be combined: give the "
                             "base scene as a file or as inline tables, not both")
        if not isinstance(ref, str):
            raise fail("scene", ref, "must be a path to a scene file (relative to the sweep file)")
        path = ref if os.path.isabs(ref) else os.path.join(base_dir, ref)
        try:
            return _sc.load_scene(path)
        except ValueError as err:
            raise ValueError(f"scene = {ref!r}: {err}") from None
    return scene_from_dict(inline)


def _field_type(path: str) -> type:
    """Python type of a scene field's default (int for beam.modes, float for omega, ...)."""
    table, key = path.split(".")
    return type(getattr(_sc._TABLE_CLASSES[table](), key))


def parse_axis(table: Mapping, where: str) -> tuple[str, tuple]:
    """Validate ``parameter`` and ``start/stop/num`` or ``values`` of one axis table."""
    if "parameter" not in table:
        raise ValueError(f"{where}.parameter: missing (the dotted scene path to sweep, "
                         f"e.g. 'forcing.omega')")
    path = table["parameter"]
    if not isinstance(path, str):
        raise fail(f"{where}.parameter", path, "must be a dotted path string like 'forcing.omega'")
    if path not in _sc.valid_paths():
        try:
            with_value(Scene(), path, None)   # raises the scene layer's "did you mean" message
        except ValueError as err:
            raise ValueError(f"{where}.parameter: {err}") from None
    has_range = [k for k in ("start", "stop", "num") if k in table]
    if "values" in table:
        if has_range:
            raise ValueError(f"{where}.values and {where}.{has_range[0]} cannot be combined: "
                             "give either values = [...] or start, stop and num")
        return path, _axis_values(table["values"], path, where)
    missing = [k for k in ("start", "stop", "num") if k not in table]
    if missing:
        raise ValueError(f"{where}.{missing[0]}: missing (give start, stop and num, "
                         "or values = [...])")
    return path, _axis_range(table, path, where)


def _axis_values(values, path: str, where: str) -> tuple:
    """``values = [...]``: numbers or strings, distinct, cleaned as the scene does (4 -> 4.0)."""
    if not isinstance(values, list) or not values:
        raise fail(f"{where}.values", values, "must be a non-empty list of numbers or strings")
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            raise fail(f"{where}.values[{i}]", v, "must be a number or a string")
    if len(values) > MAX_POINTS:
        raise fail(f"{where}.values", values, f"at most {MAX_POINTS} values")
    if _field_type(path) in (float, type(None)):
        values = list(values)
        for i, v in enumerate(values):
            if isinstance(v, int):
                values[i] = _sc._number(f"{where}.values[{i}]", v)
    if len(set(values)) != len(values):
        raise fail(f"{where}.values", values, "values must be distinct (they are coordinates)")
    return tuple(values)


def _axis_range(table: Mapping, path: str, where: str) -> tuple:
    """``start/stop/num``: num evenly spaced values, stop included (whole for integer fields)."""
    start = _sc._number(f"{where}.start", table["start"])
    stop = _sc._number(f"{where}.stop", table["stop"])
    num = _sc._integer(f"{where}.num", table["num"], lo=1, hi=MAX_POINTS)
    if num > 1 and start == stop:
        raise fail(f"{where}.stop", stop, f"must differ from {where}.start when num > 1")
    if not math.isfinite(stop - start):
        raise fail(f"{where}.stop", stop, f"stop - start overflows (start = {_sc._show(start)}); "
                   "choose a smaller range")
    grid = np.linspace(start, stop, num)
    if _field_type(path) is int:
        if not np.all(grid == np.round(grid)):
            raise fail(f"{where}.num", num, f"{path} is an integer field and start/stop/num give "
                       "non-integer values; choose them so every value is whole, or use values")
        return tuple(int(v) for v in np.round(grid))
    if _field_type(path) is not float:
        raise fail(f"{where}.parameter", path, "start/stop/num need a numeric field; "
                   "use values = [...] for this one")
    return tuple(float(v) for v in grid)


# Names that ``Dataset.sel``/``isel`` take as their own keywords: a dimension so named cannot
# be selected in keyword form (``ds.sel(method="exact")`` means a fill method).
XARRAY_KEYWORDS = frozenset({"method", "tolerance", "drop", "indexers", "missing_dims"})


def axis_names(paths: list[str]) -> list[str]:
    """Dimension names: the last part of each path, or the whole path (``solver_method``) if
    those collide with each other or with an xarray keyword."""
    names = [p.rsplit(".", 1)[-1] for p in paths]
    if len(set(names)) < len(names) or XARRAY_KEYWORDS.intersection(names):
        names = [p.replace(".", "_") for p in paths]
    return names
