"""Parametric sweeps: sweep files -> chunks of points -> joblib/Dask -> one xarray.Dataset.

A sweep file is TOML.  The base scene is either a scene file (``scene = "file.toml"``, a path
relative to the sweep file) or inline scene tables (``[beam]``, ``[obstacle]``, ``[forcing]``,
``[initial]``, ``[solver]``, ``[output]``; absent tables mean the scene defaults), never both.
``kind`` selects the sweep: ``"bifurcation"`` (the default) or ``"timing"``.

Bifurcation sweeps (DESIGN.md section 4)::

    scene = "forced.toml"
    [sweep]
    parameter = "forcing.omega"   # dotted path into the scene (any scalar field)
    start = 5.0                   # start/stop/num: num evenly spaced values, stop included
    stop = 40.0
    num = 400                     # or values = [...] (numbers, or strings for e.g. obstacle.law)
    continuation = "none"         # "none" | "up" | "down" | "both"
    transient_periods = 200       # forcing periods simulated before recording
    record_periods = 50           # stroboscopic samples recorded per point
    max_period = 32               # longest orbit period looked for (default 32)
    tolerance = 1e-6              # period detection, relative (see classify_orbit)
    chunks = 64                   # optional: work chunks ("none") or segments per chain
    [sweep.grid]                  # optional second parameter: a 2-D grid
    parameter = "forcing.amplitude"
    values = [60.0, 72.0]         # or start/stop/num

Every point runs from t = 0 to t = (transient_periods + record_periods) * 2 pi/omega, so
it ends at forcing phase zero; ``solver.t_end`` of the scene is not used.  The state is
sampled at t = k 2 pi/omega, k = transient_periods ... transient_periods + record_periods - 1
(the ``period`` coordinate holds k).  Integer fields (``beam.modes``, ``solver.max_impacts``)
accept start/stop/num only when every value is a whole number.

Continuation: ``"none"``: every point starts from the scene's initial state.  ``"up"``
(``"down"``): the points are visited in increasing (decreasing) order of the parameter and
each starts from its neighbour's final state, at forcing phase zero with the clock restarted
at t = 0.  If the neighbour stopped early (e.g. ``chatter``) its last stroboscopic sample is
used instead (also at phase zero); if it has none, the state the neighbour started from.
``"both"`` runs both chains and adds a ``direction`` dimension (``"up"``, ``"down"``).  With
a grid, each value of the second parameter is a separate chain along the first.

Timing sweeps (``kind = "timing"``: the paper's Fig. 13 and work-precision studies)::

    kind = "timing"
    scene = "forced.toml"
    [sweep]
    laws = ["impulse", "penalty"]   # default: every implemented law the base scene can run
                                    # (collocation needs obstacle.points for each mode count);
                                    # skipped ones are named in the attribute ``skipped``
    methods = ["exact", "dopri5"]   # default: every implemented method runnable from the
                                    # base scene (rk4/scan need solver.dt: skipped without it)
    modes = [1, 2, 3]               # beam.modes values
    repeats = 5                     # timed runs per case (wall_time_median = their median)
    error_samples = 1000            # times in [0, t_end] where w(x_i) is compared with exact
    [sweep.settings]                # optional solver overrides per method; at most one key
                                    # per method may be a list: that method's ladder
    dopri5 = { rtol = [1e-4, 1e-6, 1e-8], atol = 1e-14 }
    rk4 = { dt = [2e-3, 1e-3, 5e-4] }

A case is (law, method, modes, setting): ``setting`` is the rung of the method's ladder
(length L = the longest ladder, 1 without ladders; a method with a shorter ladder, or none,
has NaN / status ``no_setting`` beyond its own rungs).  ``setting_name(method)`` is the
ladder's solver key ("" without one), ``setting_value(method, setting)`` its value and
``solver_settings(method, setting)`` every override of the rung ("rtol=1e-06, atol=1e-14").
Settings may not change ``method`` or ``t_end``: every case runs the base scene's horizon.

Each (law, modes) pair is one unit of work: the ``exact`` reference (the base scene's solver
with method exact and the scalar overrides of ``settings.exact``, if any) is run once with
``error_samples`` samples, then every case once untimed (warm-up: compilation and caches;
it also gives the errors, ``impacts``, ``steps``, ``rejected_steps``) and ``repeats`` times
timed (``prepare`` + the run, no Dataset, no samples, no energy audit).  Errors against the
reference (NaN unless both runs reached t_end with status ok):

- ``error``: max |w(x_i, t) - w_exact(x_i, t)| over the ``error_samples`` times;
- ``impact_time_error``: for each exact impact the distance to the nearest impact of the case,
  max over the exact impacts (inf if the case has none and exact has some);
- ``missed_impacts``: exact impact count minus the case's (negative: extra impacts);
- ``state_error``: max over matched impacts (mutual nearest in time) of |v+ - v+_exact|
  divided by max |v-_exact| over the exact impacts;
- ``energy_error``: |E_final - E_final_exact| / max(E_initial, E_final_exact), where E is the
  modal energy plus the penalty spring's stored energy at t_end.

Wall times are measured inside the worker; with ``--jobs 2`` on two cores the runs compete
with each other, so use ``--jobs 1`` for timings you report.

Driver: the points are grouped into units of work (one point, or one continuation chain) and
the units into chunks of about equal expected cost (cost ~ periods x T^2 x modes: low forcing
frequencies drive more impacts per unit time).  The chunking depends only on the sweep file,
never on the number of jobs, and every point is computed the same way in any process, so the
dataset is bit-identical for any ``jobs`` and backend except ``wall_time``.  Continuation
chains are cut into segments of equal expected cost; segment w of every chain runs in wave w,
starting from the state the previous segment handed on.  Only the parent process writes
files: each finished chunk goes to ``<output>.parts/chunk-NNNNNN.npz`` (temp file, then
``os.replace``), with ``fingerprint.json`` (sha256 of the sweep file text, the resolved base
scene and the package version).  ``resume=True`` loads the finished chunks after checking the
fingerprint; a mismatch is an error, never a silent mix.

Distributed: ``scheduler="tcp://host:8786"`` runs the same chunks through joblib's dask
backend on an existing cluster (every worker needs the same vibroimpact version installed:
``pip install 'vibroimpact[dask]'`` there, then ``dask scheduler`` / ``dask worker ADDRESS
--nthreads 1`` and ``vibroimpact sweep S.toml -o OUT.nc --scheduler tcp://host:8786``);
``dask_local=N`` starts a local cluster of N single-threaded worker processes.

A point that raises gets status ``error`` (code -1, message in ``message``), a point whose
state is not finite ``nonfinite``; either way the sweep goes on.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._version import __version__
from . import modal
from . import scene as _sc
from .kernels import status as st
from .scene import Scene, scene_from_dict, scene_to_toml, with_value
from .engine import prepare
from .io import atomic_write
from .engine import run as run_model

__all__ = [
    "KINDS",
    "CONTINUATIONS",
    "ERROR",
    "STATUS_NAMES",
    "Axis",
    "MethodSettings",
    "impact_errors",
    "SweepSpec",
    "load_sweep",
    "sweep_from_dict",
    "sweep_fingerprint",
    "point_scene",
    "strobe_times",
    "classify_orbit",
    "simulate_point",
    "plan_chunks",
    "run_sweep",
    "write_sweep",
    "checkpoint_dir_for",
]

KINDS = ("bifurcation", "timing")
CONTINUATIONS = ("none", "up", "down", "both")
ERROR = -1
"""Status code of a point whose simulation raised a Python exception."""
STATUS_NAMES = {ERROR: "error", **st.NAMES}
"""Every status code a sweep dataset can hold (kernel codes plus ``error``)."""

DEFAULT_CHUNKS = 64
DEFAULT_SEGMENTS = 8
SCENE_TABLES = _sc.TABLES
SWEEP_KEYS = ("parameter", "start", "stop", "num", "values", "continuation",
              "transient_periods", "record_periods", "max_period", "tolerance", "chunks", "grid")
GRID_KEYS = ("parameter", "start", "stop", "num", "values")
TIMING_KEYS = ("laws", "methods", "modes", "repeats", "error_samples", "chunks", "settings")
MAX_POINTS = 10_000_000
MAX_RECORD = 100_000


# --------------------------------------------------------------------------- the spec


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
    """A validated sweep: the base scene, the axes and the settings of its kind.

    For ``kind = "timing"`` the axes are (law, method, modes) and ``methods``/``laws`` were
    resolved against the implemented sets (and, by default, what the base scene can run) when
    the file was loaded; ``settings`` holds ((method, MethodSettings), ...) from
    ``[sweep.settings]`` and ``n_settings`` the length of the setting dimension.
    """

    kind: str
    base: Scene
    text: str
    source: str
    axes: tuple[Axis, ...]
    continuation: str = "none"
    transient_periods: int = 200
    record_periods: int = 50
    max_period: int = 32
    tolerance: float = 1e-6
    chunks: int | None = None
    repeats: int = 5
    error_samples: int = 1000
    skipped: tuple[str, ...] = ()
    settings: tuple = ()          # timing: ((method, MethodSettings), ...)

    @property
    def directions(self) -> tuple[str, ...]:
        c = self.continuation
        return ("up", "down") if c == "both" else (c,)

    @property
    def shape(self) -> tuple[int, ...]:
        """Point grid: (directions, n1, n2) for bifurcation, (laws, modes) for timing."""
        if self.kind == "timing":
            return (len(self.axes[0].values), len(self.axes[2].values))
        n2 = len(self.axes[1].values) if len(self.axes) > 1 else 1
        return (len(self.directions), len(self.axes[0].values), n2)

    @property
    def n_settings(self) -> int:
        """Timing: length of the setting dimension (the longest ladder, 1 without ladders)."""
        methods = self.axes[1].values if self.kind == "timing" else ()
        return max([dict(self.settings).get(m, MethodSettings()).rungs for m in methods] or [1])

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    @property
    def n_modes_max(self) -> int:
        if self.kind == "timing":
            return max(self.axes[2].values)
        return max(_point_modes(self, pid) for pid in range(self.n_points))


def _fail(field_name, value, rule):
    return _sc._fail(field_name, value, rule)


def _keys_ok(table: Mapping, allowed: tuple[str, ...], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ValueError(f"{where}.{_sc._name(key)}: unknown key{_sc._suggest(key, allowed)} "
                             f"(allowed: {', '.join(allowed)})")


def _field_type(path: str) -> type:
    """Python type of a scene field's default (int for beam.modes, float for omega, ...)."""
    table, key = path.split(".")
    return type(getattr(_sc._TABLE_CLASSES[table](), key))


def _axis(table: Mapping, where: str) -> tuple[str, tuple]:
    """Validate ``parameter`` and ``start/stop/num`` or ``values`` of one axis table."""
    if "parameter" not in table:
        raise ValueError(f"{where}.parameter: missing (the dotted scene path to sweep, "
                         f"e.g. 'forcing.omega')")
    path = table["parameter"]
    if not isinstance(path, str):
        raise _fail(f"{where}.parameter", path, "must be a dotted path string like 'forcing.omega'")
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
        values = table["values"]
        if not isinstance(values, list) or not values:
            raise _fail(f"{where}.values", values, "must be a non-empty list of numbers or strings")
        for i, v in enumerate(values):
            if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                raise _fail(f"{where}.values[{i}]", v, "must be a number or a string")
        if len(values) > MAX_POINTS:
            raise _fail(f"{where}.values", values, f"at most {MAX_POINTS} values")
        if _field_type(path) in (float, type(None)):   # cleaned as the scene does: 4 -> 4.0
            values = list(values)
            for i, v in enumerate(values):
                if isinstance(v, int):
                    values[i] = _sc._number(f"{where}.values[{i}]", v)
        if len(set(values)) != len(values):
            raise _fail(f"{where}.values", values, "values must be distinct (they are coordinates)")
        return path, tuple(values)
    missing = [k for k in ("start", "stop", "num") if k not in table]
    if missing:
        raise ValueError(f"{where}.{missing[0]}: missing (give start, stop and num, "
                         "or values = [...])")
    start = _sc._number(f"{where}.start", table["start"])
    stop = _sc._number(f"{where}.stop", table["stop"])
    num = _sc._integer(f"{where}.num", table["num"], lo=1, hi=MAX_POINTS)
    if num > 1 and start == stop:
        raise _fail(f"{where}.stop", stop, f"must differ from {where}.start when num > 1")
    if not math.isfinite(stop - start):
        raise _fail(f"{where}.stop", stop, f"stop - start overflows (start = {_sc._show(start)}); "
                    "choose a smaller range")
    grid = np.linspace(start, stop, num)
    if _field_type(path) is int:
        if not np.all(grid == np.round(grid)):
            raise _fail(f"{where}.num", num, f"{path} is an integer field and start/stop/num give "
                        "non-integer values; choose them so every value is whole, or use values")
        return path, tuple(int(v) for v in np.round(grid))
    if _field_type(path) is not float:
        raise _fail(f"{where}.parameter", path, "start/stop/num need a numeric field; "
                    "use values = [...] for this one")
    return path, tuple(float(v) for v in grid)


def _axis_names(paths: list[str]) -> list[str]:
    names = [p.rsplit(".", 1)[-1] for p in paths]
    if len(set(names)) < len(names):
        names = [p.replace(".", "_") for p in paths]
    return names


def _base_scene(data: Mapping, base_dir: str, source: str) -> tuple[Scene, str]:
    """The base scene and its provenance (scene file path, or "inline")."""
    inline = {k: v for k, v in data.items() if k in SCENE_TABLES}
    if "scene" in data:
        ref = data["scene"]
        if inline:
            raise ValueError(f"scene and [{next(iter(inline))}] cannot be combined: give the "
                             "base scene as a file or as inline tables, not both")
        if not isinstance(ref, str):
            raise _fail("scene", ref, "must be a path to a scene file (relative to the sweep file)")
        path = ref if os.path.isabs(ref) else os.path.join(base_dir, ref)
        try:
            return _sc.load_scene(path), path
        except ValueError as err:
            raise ValueError(f"scene = {ref!r}: {err}") from None
    return scene_from_dict(inline), "inline"


def sweep_from_dict(data: Mapping[str, Any], *, text: str = "", source: str = "<sweep>",
                    base_dir: str = ".") -> SweepSpec:
    """Validate a parsed sweep file (``text`` is kept for provenance and the fingerprint).

    Every problem is a ``ValueError`` whose message names the field (``sweep.num``,
    ``sweep.grid.parameter``, ``forcing.omega``, ...).  Every point's scene is built and
    validated here, so a bad value fails before any work starts.
    """
    allowed = ("scene", "kind", "sweep", *SCENE_TABLES)
    _keys_ok_top(data, allowed)
    kind = data.get("kind", "bifurcation")
    if kind not in KINDS:
        raise _fail("kind", kind, f"unknown sweep kind{_sc._suggest(str(kind), KINDS)} "
                    f"(allowed: {', '.join(KINDS)})")
    base, _ = _base_scene(data, base_dir, source)
    table = data.get("sweep")
    if not isinstance(table, Mapping):
        raise ValueError("sweep: missing [sweep] table (parameter, start/stop/num or values, ...)"
                         if table is None else f"sweep = {table!r}: must be a table")
    if kind == "timing":
        return _timing_spec(table, base, text, source)
    _keys_ok(table, SWEEP_KEYS, "sweep")
    path1, values1 = _axis(table, "sweep")
    paths, valuess = [path1], [values1]
    if "grid" in table:
        grid = table["grid"]
        if not isinstance(grid, Mapping):
            raise _fail("sweep.grid", grid, "must be a table ([sweep.grid] with parameter and values)")
        _keys_ok(grid, GRID_KEYS, "sweep.grid")
        path2, values2 = _axis(grid, "sweep.grid")
        if path2 == path1:
            raise _fail("sweep.grid.parameter", path2, "must differ from sweep.parameter")
        paths.append(path2)
        valuess.append(values2)
    if len(valuess) > 1 and len(valuess[0]) * len(valuess[1]) > MAX_POINTS:
        given = "values" if "values" in table["grid"] else "num"
        raise _fail(f"sweep.grid.{given}", len(valuess[1]) if given == "num" else valuess[1],
                    f"the grid has {len(valuess[0])} x {len(valuess[1])} = "
                    f"{len(valuess[0]) * len(valuess[1])} points, more than {MAX_POINTS}")
    names = _axis_names(paths)
    axes = tuple(Axis(p, n, v) for p, n, v in zip(paths, names, valuess))
    cont = _sc._choice("sweep.continuation", table.get("continuation", "none"), CONTINUATIONS)
    tr = _sc._integer("sweep.transient_periods", table.get("transient_periods", 200), lo=0,
                      hi=MAX_RECORD * 100)
    rec = _sc._integer("sweep.record_periods", table.get("record_periods", 50), lo=1, hi=MAX_RECORD)
    maxp = _sc._integer("sweep.max_period", table.get("max_period", 32), lo=1, hi=MAX_RECORD,
                        why="orbits longer than record_periods // 2 cannot be detected")
    tol = _sc._number("sweep.tolerance", table.get("tolerance", 1e-6), lo=0.0, hi=1.0, lo_open=True)
    chunks = table.get("chunks")
    if chunks is not None:
        chunks = _sc._integer("sweep.chunks", chunks, lo=1)
    spec = SweepSpec(kind=kind, base=base, text=text, source=source, axes=axes,
                     continuation=cont, transient_periods=tr, record_periods=rec,
                     max_period=maxp, tolerance=tol, chunks=chunks)
    _check_points(spec, table)
    return spec


def _keys_ok_top(data: Mapping, allowed: tuple[str, ...]) -> None:
    if not isinstance(data, Mapping):
        raise ValueError("sweep file: must be a TOML table")
    for key in data:
        if key not in allowed:
            raise ValueError(f"{_sc._name(key)}: unknown key or table{_sc._suggest(key, allowed)} "
                             f"(allowed: {', '.join(allowed)})")


def _check_points(spec: SweepSpec, table: Mapping) -> None:
    """Build each point's scene once: values the scene rejects fail here, naming the field."""
    for axis, where in zip(spec.axes, ("sweep", "sweep.grid")):
        given = "values" in (table.get("grid", {}) if where == "sweep.grid" else table)
        for i, v in enumerate(axis.values):
            try:
                with_value(spec.base, axis.path, v)
            except ValueError as err:
                label = f"{where}.values[{i}]" if given else f"{where}.start/stop/num (value {i})"
                raise ValueError(f"{label}: {err}") from None
    _, n1, n2 = spec.shape
    for j in range(n2):
        for i in range(n1):
            try:
                scene = point_scene(spec, i + j * n1)
            except ValueError as err:
                raise ValueError(f"sweep point {_point_label(spec, i, j)}: {err}") from None
            if scene.forcing.omega <= 0.0:
                raise _fail("forcing.omega", scene.forcing.omega,
                            f"must be > 0 in a bifurcation sweep (samples are taken every forcing "
                            f"period 2 pi/omega; point {_point_label(spec, i, j)})")


def _point_label(spec: SweepSpec, i: int, j: int) -> str:
    parts = [f"{spec.axes[0].path} = {spec.axes[0].values[i]!r}"]
    if len(spec.axes) > 1:
        parts.append(f"{spec.axes[1].path} = {spec.axes[1].values[j]!r}")
    return ", ".join(parts)


SETTINGS_FORBIDDEN = ("method", "t_end")
"""Solver keys a timing sweep's settings may not override (the method is the axis, and every
case runs the same horizon)."""
FIXED_STEP_METHODS = ("rk4", "scan")
NO_SETTING = -2
"""Status of a (method, setting) cell beyond the method's ladder (no such case)."""
TIMING_STATUS_NAMES = {**STATUS_NAMES, NO_SETTING: "no_setting"}


@dataclass(frozen=True)
class MethodSettings:
    """Solver overrides of one method in a timing sweep: scalar ``fixed`` (key, value) pairs
    and an optional ladder: the solver ``key`` and its ``values`` (one case per value)."""

    fixed: tuple = ()
    key: str = ""
    values: tuple = ()

    @property
    def rungs(self) -> int:
        return len(self.values) if self.key else 1

    def overrides(self, rung: int) -> dict:
        """Solver key -> value of one rung (the ladder's key first)."""
        out = {self.key: self.values[rung]} if self.key else {}
        out.update(self.fixed)
        return out

    def describe(self, rung: int) -> str:
        """The overrides of one rung, e.g. ``"rtol=1e-06, atol=1e-14"``."""
        return ", ".join(f"{k}={_setting_text(v)}" for k, v in self.overrides(rung).items())

    def text(self) -> str:
        """The whole entry, e.g. ``"rtol=[0.0001, 1e-06], atol=1e-14"``."""
        parts = ([f"{self.key}=[{', '.join(_setting_text(v) for v in self.values)}]"]
                 if self.key else [])
        return ", ".join(parts + [f"{k}={_setting_text(v)}" for k, v in self.fixed])


def _setting_text(v) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return repr(v) if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else str(v)
    return f"{v:g}"


def _solver_setting_keys() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(_sc.Solver) if f.name not in SETTINGS_FORBIDDEN)


def _settings_table(table: Mapping, methods_given: list | None) -> dict[str, MethodSettings]:
    """Validate ``[sweep.settings]``: method -> MethodSettings (methods checked later)."""
    raw = table.get("settings")
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise _fail("sweep.settings", raw, "must be a table of method = { solver key = value "
                    "or [ladder values] } (e.g. dopri5 = { rtol = [1e-6, 1e-9] })")
    keys = _solver_setting_keys()
    out = {}
    for method, entry in raw.items():
        where = f"sweep.settings.{_sc._name(method)}"
        if method not in _sc.METHODS:
            raise ValueError(f"{where}: unknown method{_sc._suggest(str(method), _sc.METHODS)} "
                             f"(allowed: {', '.join(_sc.METHODS)})")
        if methods_given is not None and method not in methods_given:
            raise ValueError(f"{where}: method {method!r} is not in sweep.methods "
                             f"({', '.join(map(str, methods_given))}); add it there or remove "
                             "its settings")
        if not isinstance(entry, Mapping):
            raise _fail(where, entry, "must be a table of solver keys, e.g. "
                        f"{method} = {{ dt = [1e-3, 5e-4] }}")
        fixed, key, values = [], "", ()
        for k, v in entry.items():
            if k in SETTINGS_FORBIDDEN:
                raise ValueError(f"{where}.{k}: cannot be set per method (the method is the "
                                 "sweep axis and every case runs the base scene's solver.t_end)")
            if k not in keys:
                raise ValueError(f"{where}.{_sc._name(k)}: unknown solver key"
                                 f"{_sc._suggest(str(k), keys)} (allowed: {', '.join(keys)})")
            if isinstance(v, list):
                if key:
                    raise _fail(f"{where}.{k}", v, f"only one key of a method may be a list (the "
                                f"ladder), and {where}.{key} is one already")
                if not v:
                    raise _fail(f"{where}.{k}", v, "a ladder must be a non-empty list of numbers")
                for i, x in enumerate(v):
                    if isinstance(x, bool) or not isinstance(x, (int, float)):
                        raise _fail(f"{where}.{k}[{i}]", x, "a ladder value must be a number")
                if len(set(v)) != len(v):
                    raise _fail(f"{where}.{k}", v, "ladder values must be distinct")
                key, values = k, tuple(v)
            else:
                fixed.append((k, v))
        out[method] = MethodSettings(fixed=tuple(fixed), key=key, values=values)
    return out


def _case_label(law, modes, method, settings: MethodSettings | None = None, rung: int = 0) -> str:
    label = f"sweep case law = {law!r}, modes = {modes}, method = {method!r}"
    if settings is not None and settings.key:
        label += (f", sweep.settings.{method}.{settings.key}[{rung}] = "
                  f"{_sc._show(settings.values[rung])}")
    return label


def _timing_spec(table: Mapping, base: Scene, text: str, source: str) -> SweepSpec:
    _keys_ok(table, TIMING_KEYS, "sweep")
    skipped = []

    def names(key, known, implemented):
        given = table.get(key)
        if given is None:
            return [n for n in known if n in implemented]
        if not isinstance(given, list) or not given:
            raise _fail(f"sweep.{key}", given, f"must be a non-empty list (known: {', '.join(known)})")
        out = []
        for i, n in enumerate(given):
            _sc._choice(f"sweep.{key}[{i}]", n, known)
            if n in out:
                raise _fail(f"sweep.{key}", given, f"{n!r} is listed twice")
            if n in implemented:
                out.append(n)
            else:
                skipped.append(f"{key[:-1]} {n} (not implemented in this version)")
        if not out:
            raise _fail(f"sweep.{key}", given, f"none is implemented in this version "
                        f"(available: {', '.join(sorted(implemented))})")
        return out

    laws = names("laws", _sc.LAWS, _sc.IMPLEMENTED_LAWS)
    given_methods = table.get("methods")
    methods = names("methods", _sc.METHODS, _sc.IMPLEMENTED_METHODS)
    settings = _settings_table(table, methods if given_methods is not None else None)
    for method in settings:
        if method not in methods:       # default methods: a known but unimplemented one
            raise ValueError(f"sweep.settings.{method}: method {method!r} is not implemented in "
                             f"this version (available: {', '.join(sorted(_sc.IMPLEMENTED_METHODS))})")

    def has_dt(method):
        s = settings.get(method)
        return base.solver.dt is not None or (s is not None and ("dt" in dict(s.fixed)
                                                                 or s.key == "dt"))

    for i, method in enumerate(list(methods)):
        if method in FIXED_STEP_METHODS and not has_dt(method):
            if given_methods is None:
                methods.remove(method)
                skipped.append(f"method {method} (needs a fixed step solver.dt: give "
                               f"sweep.settings.{method} = {{ dt = ... }})")
            else:
                raise ValueError(
                    f"sweep.methods[{given_methods.index(method)}] = {method!r}: needs a fixed step "
                    f"solver.dt, and neither sweep.settings.{method} nor the base scene's [solver] "
                    f"gives one; add e.g. [sweep.settings] {method} = {{ dt = [1e-3, 5e-4] }}")
    if not methods:
        raise _fail("sweep.methods", given_methods, "no method is left to run")
    modes = table.get("modes", [base.beam.modes])
    if not isinstance(modes, list) or not modes:
        raise _fail("sweep.modes", modes, "must be a non-empty list of integers >= 1")
    modes = [_sc._integer(f"sweep.modes[{i}]", m, lo=1, hi=_sc.MAX_MODES) for i, m in enumerate(modes)]
    if len(set(modes)) != len(modes):
        raise _fail("sweep.modes", modes, "values must be distinct")
    repeats = _sc._integer("sweep.repeats", table.get("repeats", 5), lo=1, hi=10_000)
    samples = _sc._integer("sweep.error_samples", table.get("error_samples", 1000), lo=2, hi=10_000_000)
    chunks = table.get("chunks")
    if chunks is not None:
        chunks = _sc._integer("sweep.chunks", chunks, lo=1)
    axes = (Axis("obstacle.law", "law", tuple(laws)), Axis("solver.method", "method", tuple(methods)),
            Axis("beam.modes", "modes", tuple(modes)))
    spec = SweepSpec(kind="timing", base=base, text=text, source=source, axes=axes,
                     repeats=repeats, error_samples=samples, chunks=chunks, skipped=tuple(skipped),
                     settings=tuple((m, settings[m]) for m in methods if m in settings))
    if table.get("laws") is None:       # default laws: only those the base scene can run
        runnable = []
        for law in laws:
            try:
                for m in modes:
                    _reference_scene(spec, law, m)
                runnable.append(law)
            except ValueError as err:
                skipped.append(f"law {law} (cannot run from the base scene: {err})")
        if not runnable:
            raise ValueError(f"sweep.laws: no law can run from the base scene ({skipped[-1]})")
        laws = runnable
        axes = (Axis("obstacle.law", "law", tuple(laws)), axes[1], axes[2])
        spec = dataclasses.replace(spec, axes=axes, skipped=tuple(skipped))
    for law in laws:                    # the exact reference of every (law, modes)
        for m in modes:
            try:
                _reference_scene(spec, law, m)
            except ValueError as err:
                raise ValueError(f"{_case_label(law, m, 'exact')} (the exact reference of the "
                                 f"errors): {err}") from None
    if given_methods is None:           # default methods: drop those the base scene cannot run
        runnable = []
        for method in methods:
            if method in settings:      # the user's own settings: their errors are reported
                runnable.append(method)
                continue
            try:
                for law in laws:
                    for m in modes:
                        _timing_scene(spec, law, m, method)
                runnable.append(method)
            except ValueError as err:
                skipped.append(f"method {method} (cannot run from the base scene: {err})")
        if not runnable:
            raise ValueError(f"sweep.methods: no method can run from the base scene ({skipped[-1]})")
        if len(runnable) < len(methods):
            methods = runnable
            spec = dataclasses.replace(
                spec, axes=(spec.axes[0], Axis("solver.method", "method", tuple(methods)),
                            spec.axes[2]), skipped=tuple(skipped))
    for law in laws:
        for m in modes:
            for method in methods:
                s = _method_settings(spec, method)
                for rung in range(s.rungs):
                    try:
                        _timing_scene(spec, law, m, method, rung)
                    except ValueError as err:
                        raise ValueError(f"{_case_label(law, m, method, s, rung)}: {err}") from None
    return spec


def load_sweep(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and validate a sweep file; errors are ``ValueError`` starting with the file name."""
    name = os.fspath(path)
    text, data = _sc._read_toml(path, "sweep")
    base_dir = os.path.dirname(os.path.abspath(name))
    try:
        return sweep_from_dict(data, text=text, source=name, base_dir=base_dir)
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None


def sweep_fingerprint(spec: SweepSpec) -> str:
    """sha256 of the package version, the sweep file text and the resolved base scene."""
    h = hashlib.sha256()
    for part in (__version__, spec.kind, spec.text, scene_to_toml(spec.base)):
        h.update(part.encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()


# --------------------------------------------------------------------------- points


def _unflat(spec: SweepSpec, pid: int) -> tuple[int, int, int]:
    nd, n1, n2 = spec.shape
    d, rest = divmod(pid, n1 * n2)
    j, i = divmod(rest, n1)
    return d, i, j


def point_scene(spec: SweepSpec, pid: int) -> Scene:
    """Scene of flat point ``pid`` = (direction * n2 + j) * n1 + i of a bifurcation sweep."""
    _, i, j = _unflat(spec, pid)
    scene = with_value(spec.base, spec.axes[0].path, spec.axes[0].values[i])
    if len(spec.axes) > 1:
        scene = with_value(scene, spec.axes[1].path, spec.axes[1].values[j])
    return scene


def _point_modes(spec: SweepSpec, pid: int) -> int:
    for axis, idx in zip(spec.axes, _unflat(spec, pid)[1:]):
        if axis.path == "beam.modes":
            return int(axis.values[idx])
    return spec.base.beam.modes


def _point_omega(spec: SweepSpec, pid: int) -> float:
    for axis, idx in zip(spec.axes, _unflat(spec, pid)[1:]):
        if axis.path == "forcing.omega":
            return float(axis.values[idx])
    return spec.base.forcing.omega


def _point_cost(spec: SweepSpec, pid: int) -> float:
    """Expected relative cost of one point (only balances chunks; results never depend on it)."""
    period = 2.0 * math.pi / _point_omega(spec, pid)
    return (spec.transient_periods + spec.record_periods) * period * period * _point_modes(spec, pid)


def strobe_times(omega: float, transient_periods: int, record_periods: int) -> np.ndarray:
    """t = k 2 pi/omega for k = transient ... transient + record - 1 (forcing phase zero)."""
    period = 2.0 * math.pi / omega
    return np.arange(transient_periods, transient_periods + record_periods) * period


def classify_orbit(states: np.ndarray, omega: np.ndarray, max_period: int,
                   tolerance: float) -> int:
    """Smallest p <= min(max_period, len(states) // 2) with states[k + p] ~ states[k] for all k.

    ``states`` is (k, 2n): modal displacements then velocities at consecutive stroboscopic
    samples; ``omega`` the n natural frequencies.  Distances are in the energy norm
    ||(omega eta, eta')|| (sqrt(2E)), relative to the largest norm in the window:
    p qualifies if max_k ||x_{k+p} - x_k|| <= tolerance * max_k ||x_k||.  The orbit must be seen
    at least twice in the window.  Returns 0 if no p qualifies or a sample is not finite.
    """
    states = np.asarray(states, dtype=np.float64)
    m = states.shape[0]
    n = omega.shape[0]
    if m < 2 or not np.all(np.isfinite(states)):
        return 0
    x = np.concatenate([states[:, :n] * omega, states[:, n:2 * n]], axis=1)
    scale = float(np.max(np.sqrt(np.sum(x * x, axis=1))))
    limit = tolerance * scale
    top = min(max_period, m // 2)
    if top < 1:
        return 0
    # cheap filter: the last sample must match the one p periods earlier
    last = np.sqrt(np.sum((x[-1] - x[-1 - np.arange(1, top + 1)]) ** 2, axis=1))
    for p in np.flatnonzero(last <= limit) + 1:
        p = int(p)
        diff = x[p:] - x[:-p]
        if float(np.max(np.sqrt(np.sum(diff * diff, axis=1)))) <= limit:
            return p
    return 0


def _fit(vector: np.ndarray, n: int) -> np.ndarray:
    """A modal vector for n modes: truncated, or padded with zeros (beam.modes sweeps)."""
    out = np.zeros(n)
    k = min(n, vector.shape[0])
    out[:k] = vector[:k]
    return out


def _model_for_state(model, scene: Scene, eta: np.ndarray, deta: np.ndarray):
    """The model, or one that keeps every mode if the start state moves a dropped mode.

    ``prepare`` decides which modes to simulate from the scene's own initial state; a
    continuation start state may move modes that the scene would drop (when the swept
    parameter moves x_i or x_f), and those must not be lost.
    """
    mask = np.zeros(model.n_modes, dtype=bool)
    mask[model.active] = True
    moving = (eta != 0.0) | (deta != 0.0)
    if not np.any(moving & ~mask):
        return model
    return prepare(scene, reduce=False)


def simulate_point(scene: Scene, transient_periods: int, record_periods: int, max_period: int,
                   tolerance: float, state=None) -> dict:
    """Simulate one sweep point and reduce it to stroboscopic samples and per-period data.

    ``state`` = (eta, deta) over the scene's modes starts the run there (continuation),
    else the scene's initial state.  Returns the per-point arrays of a sweep (without
    ``pid``, ``message`` and ``wall_time``); ``carry_*`` is the state for the next point.
    """
    model = prepare(scene)
    n = scene.beam.modes
    omega = scene.forcing.omega
    period = 2.0 * math.pi / omega
    tr, rec = transient_periods, record_periods
    times = strobe_times(omega, tr, rec)
    t_end = (tr + rec) * period
    eta = deta = None
    if state is not None:
        eta, deta = _fit(state[0], n), _fit(state[1], n)
        model = _model_for_state(model, scene, eta, deta)
    res = run_model(model, scene, t_end, eta=eta, deta=deta, t_record=tr * period,
                    sample_times=times, energy_audit=False)
    act = model.active
    na = act.size
    k = res.samples.shape[0]
    status = res.status
    strobe = np.full((rec, 2), np.nan)
    if k:
        strobe[:k, 0] = res.samples[:, :na] @ model.phi_impact
        strobe[:k, 1] = res.samples[:, na:] @ model.phi_impact
    if status == st.OK and not (np.all(np.isfinite(res.samples)) and np.all(np.isfinite(res.eta))
                                and np.all(np.isfinite(res.deta)) and k == rec):
        status = st.NONFINITE
    # impacts binned by forcing period; a period counts only if the run got through it
    complete = rec if status == st.OK else max(0, min(rec, int(math.floor(res.t_reached / period + 1e-9)) - tr))
    impacts = np.full(rec, np.nan)
    vmax = np.full(rec, np.nan)
    if complete:
        t_imp = res.impacts[:, 0]
        idx = np.floor(t_imp / period).astype(np.int64) - tr
        idx = np.clip(idx, 0, rec - 1)
        keep = idx < complete
        idx, v = idx[keep], res.impacts[keep, 1]
        counts = np.bincount(idx, minlength=rec)[:complete]
        impacts[:complete] = counts
        best = np.full(rec, -np.inf)
        np.maximum.at(best, idx, v)
        best = best[:complete]
        vmax[:complete] = np.where(counts > 0, best, np.nan)
    p = classify_orbit(res.samples, model.omega, max_period, tolerance) if status == st.OK else 0
    orbit_impacts = int(np.sum(impacts[rec - p:])) if p else -1
    eta_last = np.full(n, np.nan)
    deta_last = np.full(n, np.nan)
    if k == rec:
        eta_last[:] = 0.0
        deta_last[:] = 0.0
        eta_last[act] = res.samples[-1, :na]
        deta_last[act] = res.samples[-1, na:]
    # the state handed to the next point of a continuation chain (forcing phase zero)
    if status == st.OK:
        carry = (res.eta.copy(), res.deta.copy())
    elif k and np.all(np.isfinite(res.samples[k - 1])):
        ce, cd = np.zeros(n), np.zeros(n)
        ce[act] = res.samples[k - 1, :na]
        cd[act] = res.samples[k - 1, na:]
        carry = (ce, cd)
    else:
        carry = (eta, deta) if state is not None else None
    return dict(
        status=int(status), strobe=strobe, impacts=impacts, max_impact_velocity=vmax,
        orbit_period=int(p), orbit_impacts=orbit_impacts,
        periods_reached=res.t_reached / period, impacts_total=int(res.impacts_total),
        eta_last=eta_last, eta_dot_last=deta_last, eta_final=res.eta.copy(),
        eta_dot_final=res.deta.copy(), carry=carry,
    )


def _failed_point(n_modes: int, rec: int, status: int, state) -> dict:
    nan_m = np.full(n_modes, np.nan)
    return dict(status=int(status), strobe=np.full((rec, 2), np.nan), impacts=np.full(rec, np.nan),
                max_impact_velocity=np.full(rec, np.nan), orbit_period=0, orbit_impacts=-1,
                periods_reached=0.0, impacts_total=0, eta_last=nan_m, eta_dot_last=nan_m,
                eta_final=nan_m, eta_dot_final=nan_m, carry=state)


def _pad(vector, n, fill=np.nan):
    out = np.full(n, fill)
    v = np.asarray(vector, dtype=np.float64)[:n]
    out[: v.shape[0]] = v
    return out


@dataclass(frozen=True)
class _Core:
    """What a worker needs: the spec without its file text (kept in the parent)."""

    spec: SweepSpec
    n_modes_max: int


def _pin_threads():
    """Numba (and BLAS, through joblib/loky) at one thread per worker; returns the old count."""
    try:
        import numba

        old = numba.get_num_threads()
        numba.set_num_threads(1)
        return old
    except Exception:  # pragma: no cover - numba without a threading layer
        return None


def _restore_threads(old):
    if old is not None:
        import numba

        numba.set_num_threads(old)


def _bifurcation_chunk(core: _Core, pieces) -> dict:
    spec = core.spec
    rec = spec.record_periods
    nm = core.n_modes_max
    rows = []
    for ids, chained, start in pieces:
        state = start
        for pid in ids:
            t0 = time.perf_counter()
            message = ""
            given = state if chained else None
            try:
                scene = point_scene(spec, pid)
                out = simulate_point(scene, spec.transient_periods, rec, spec.max_period,
                                     spec.tolerance, state=given)
            except Exception as exc:  # one bad point never stops the sweep
                out = _failed_point(_point_modes(spec, pid), rec, ERROR, given)
                message = f"{type(exc).__name__}: {exc}"
            if out["status"] != st.OK and not message:
                message = st.MESSAGES.get(out["status"], "")
            out["wall_time"] = time.perf_counter() - t0
            out["pid"] = pid
            out["message"] = message
            state = out.pop("carry")
            out["carry_valid"] = state is not None
            out["carry_eta"] = _pad(state[0], nm, 0.0) if state is not None else np.zeros(nm)
            out["carry_deta"] = _pad(state[1], nm, 0.0) if state is not None else np.zeros(nm)
            for key in ("eta_last", "eta_dot_last", "eta_final", "eta_dot_final"):
                out[key] = _pad(out[key], nm)
            rows.append(out)
    return _stack(rows)


def _stack(rows: list[dict]) -> dict:
    result = {}
    for key in rows[0]:
        values = [r[key] for r in rows]
        result[key] = np.array(values, dtype=str) if key == "message" else np.array(values)
    return result


# --------------------------------------------------------------------------- timing


def _method_settings(spec: SweepSpec, method: str) -> MethodSettings:
    return dict(spec.settings).get(method, MethodSettings())


def _case_scene(spec: SweepSpec, law: str, modes: int, method: str, overrides: dict) -> Scene:
    """The base scene with (modes, law, method, solver overrides), validated once as a whole
    (setting the fields one by one could pass through invalid scenes, e.g. rk4 without dt)."""
    b = spec.base
    return dataclasses.replace(
        b, beam=dataclasses.replace(b.beam, modes=modes),
        obstacle=dataclasses.replace(b.obstacle, law=law),
        solver=dataclasses.replace(b.solver, method=method, **overrides))


def _timing_scene(spec: SweepSpec, law: str, modes: int, method: str, rung: int = 0) -> Scene:
    """Scene of the timing case (law, modes, method, setting rung)."""
    return _case_scene(spec, law, modes, method, _method_settings(spec, method).overrides(rung))


def _reference_scene(spec: SweepSpec, law: str, modes: int) -> Scene:
    """The exact reference of (law, modes): method exact with the scalar ``settings.exact``."""
    return _case_scene(spec, law, modes, "exact", dict(_method_settings(spec, "exact").fixed))


def _stop_history(scene: Scene, times: np.ndarray):
    model = prepare(scene)
    res = run_model(model, scene, scene.solver.t_end, sample_times=times, energy_audit=False)
    na = model.active.size
    return model, res, res.samples[:, :na] @ model.phi_impact


def _final_energy(model, res) -> float:
    return float(modal.energy(res.eta, res.deta, modal.frequencies(model.n_modes))
                 + res.energy_stored)


def _finished(res, t_end: float) -> bool:
    return res.status == st.OK and res.t_reached >= t_end * (1.0 - 1e-12)


def impact_errors(ref: np.ndarray, got: np.ndarray) -> tuple[float, float, float]:
    """(impact_time_error, missed_impacts, state_error) of impacts ``got`` against ``ref``
    (rows of IMPACT_FIELDS: time, v-, v+, ...; times increasing).

    impact_time_error: max over the reference impacts of the distance to the nearest impact
    in ``got`` (0 without reference impacts, inf if ``got`` has none).  missed_impacts:
    len(ref) - len(got).  state_error: max over matched pairs -- mutual nearest neighbours
    in time -- of |v+ - v+_ref| / max |v-_ref| (NaN without a pair or with max |v-_ref| = 0).
    """
    t_ref = np.asarray(ref[:, 0], dtype=np.float64)
    t_got = np.asarray(got[:, 0], dtype=np.float64)
    missed = float(t_ref.size - t_got.size)
    if t_ref.size == 0:
        return 0.0, missed, math.nan
    if t_got.size == 0:
        return math.inf, missed, math.nan

    def nearest(a, b):              # index in b (sorted) of the nearest value to each a
        j = np.clip(np.searchsorted(b, a), 1, max(b.size - 1, 1))
        if b.size == 1:
            return np.zeros(a.size, dtype=np.int64)
        left = b[j - 1]
        return np.where(np.abs(a - left) <= np.abs(b[j] - a), j - 1, j)

    near = nearest(t_ref, t_got)
    time_error = float(np.max(np.abs(t_got[near] - t_ref)))
    back = nearest(t_got, t_ref)
    mutual = back[near] == np.arange(t_ref.size)
    scale = float(np.max(np.abs(ref[:, 1])))
    if not np.any(mutual) or scale == 0.0:
        return time_error, missed, math.nan
    dv = np.abs(got[near[mutual], 2] - ref[mutual, 2])
    return time_error, missed, float(np.max(dv)) / scale


def _timing_chunk(core: _Core, pieces) -> dict:
    spec = core.spec
    laws, methods, modes = (a.values for a in spec.axes)
    nm, ns = len(methods), spec.n_settings
    rows = []
    for ids, _, _ in pieces:
        for pid in ids:
            li, mi = divmod(pid, len(modes))
            law, m = laws[li], modes[mi]
            wall = np.full((nm, ns, spec.repeats), np.nan)
            ints = {k: np.full((nm, ns), -1, dtype=np.int64)
                    for k in ("impacts", "steps", "rejected_steps")}
            floats = {k: np.full((nm, ns), np.nan) for k in
                      ("error", "impact_time_error", "missed_impacts", "state_error", "energy_error")}
            status = np.full((nm, ns), NO_SETTING, dtype=np.int64)
            messages = np.full((nm, ns), "", dtype=object)
            ref = None
            ref_note = ""
            try:
                ref_scene = _reference_scene(spec, law, m)
                t_end = ref_scene.solver.t_end
                times = np.linspace(0.0, t_end, spec.error_samples)
                ref_model, ref_res, w_ref = _stop_history(ref_scene, times)
                if _finished(ref_res, t_end):
                    e_ref = _final_energy(ref_model, ref_res)
                    e_init = float(modal.energy(ref_model.eta0, ref_model.deta0,
                                                modal.frequencies(ref_model.n_modes)))
                    ref = (ref_scene, ref_res, w_ref, e_ref, e_init)
                else:
                    ref_note = (f"exact reference stopped ({st.NAMES.get(ref_res.status, '?')}) "
                                f"at t = {ref_res.t_reached:.6g}: no errors")
            except Exception as exc:
                ref_note = f"exact reference: {type(exc).__name__}: {exc}"
                times = np.zeros(0)
            for c, method in enumerate(methods):
                s = _method_settings(spec, method)
                for r in range(s.rungs):
                    message = ""
                    try:
                        scene = _timing_scene(spec, law, m, method, r)
                        if ref is not None and scene == ref[0]:
                            res, w = ref[1], ref[2]        # the reference was the warm-up
                            model = None
                        else:
                            model, res, w = _stop_history(scene, times)   # warm-up, and errors
                        ints["impacts"][c, r] = res.impacts_total
                        ints["steps"][c, r] = res.steps
                        ints["rejected_steps"][c, r] = res.rejected_steps
                        status[c, r] = res.status
                        if res.status != st.OK:
                            message = st.MESSAGES.get(res.status, "")
                        if ref is not None and _finished(res, scene.solver.t_end):
                            _, ref_res, w_ref, e_ref, e_init = ref
                            floats["error"][c, r] = float(np.max(np.abs(w - w_ref)))
                            (floats["impact_time_error"][c, r], floats["missed_impacts"][c, r],
                             floats["state_error"][c, r]) = impact_errors(ref_res.impacts, res.impacts)
                            e = _final_energy(model or prepare(scene), res)
                            denom = max(e_init, e_ref)
                            diff = abs(e - e_ref)
                            floats["energy_error"][c, r] = (diff / denom if denom > 0.0
                                                            else (0.0 if diff == 0.0 else math.inf))
                        for k in range(spec.repeats):
                            t0 = time.perf_counter()
                            run_model(prepare(scene), scene, scene.solver.t_end, energy_audit=False)
                            wall[c, r, k] = time.perf_counter() - t0
                    except Exception as exc:
                        status[c, r] = ERROR
                        message = f"{type(exc).__name__}: {exc}"
                    if ref_note:
                        message = f"{message}; {ref_note}" if message else ref_note
                    messages[c, r] = message
            rows.append(dict(pid=pid, wall_time=wall, status=status,
                             message=messages.astype(str), **ints, **floats))
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def _run_chunk(core: _Core, chunk_id: int, pieces):
    """Worker entry point: one chunk in, (chunk_id, arrays) out.  Pure: writes no files."""
    old = _pin_threads()
    try:
        if core.spec.kind == "timing":
            return chunk_id, _timing_chunk(core, pieces)
        return chunk_id, _bifurcation_chunk(core, pieces)
    finally:
        _restore_threads(old)


# --------------------------------------------------------------------------- planning


@dataclass(frozen=True)
class Chunk:
    """One unit of scheduling: pieces of (point ids, chained?, chain name for the start)."""

    id: int
    wave: int
    pieces: tuple        # ((ids tuple, chained bool, previous chunk id or -1), ...)
    cost: float

    @property
    def n_points(self) -> int:
        return sum(len(p[0]) for p in self.pieces)


def _split_by_cost(costs: list[float], parts: int) -> list[tuple[int, int]]:
    """Cut a sequence into <= parts contiguous (start, stop) ranges of about equal total cost."""
    n = len(costs)
    parts = max(1, min(parts, n))
    cum = np.cumsum(costs)
    total = cum[-1]
    cuts = [0]
    for q in range(1, parts):
        c = int(np.searchsorted(cum, total * q / parts, side="left")) + 1
        c = min(max(c, cuts[-1] + 1), n - (parts - q))
        cuts.append(c)
    cuts.append(n)
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def plan_chunks(spec: SweepSpec) -> list[Chunk]:
    """Chunks of work, determined by the sweep file alone (never by the number of jobs)."""
    if spec.kind == "timing":
        n = spec.n_points
        modes = spec.axes[2].values
        rungs = sum(_method_settings(spec, m).rungs for m in spec.axes[1].values)
        costs = [rungs * (spec.repeats + 1) * modes[p % len(modes)] ** 2 for p in range(n)]
        ranges = _split_by_cost(costs, spec.chunks or n)
        return [Chunk(c, 0, ((tuple(range(a, b)), False, -1),), float(sum(costs[a:b])))
                for c, (a, b) in enumerate(ranges)]
    nd, n1, n2 = spec.shape
    if spec.continuation == "none":
        ids = list(range(spec.n_points))
        costs = [_point_cost(spec, p) for p in ids]
        ranges = _split_by_cost(costs, spec.chunks or DEFAULT_CHUNKS)
        return [Chunk(c, 0, ((tuple(ids[a:b]), False, -1),), float(sum(costs[a:b])))
                for c, (a, b) in enumerate(ranges)]
    axis = spec.axes[0]
    order = (sorted(range(n1), key=lambda i: axis.values[i]) if axis.numeric else list(range(n1)))
    chains = []
    for d, direction in enumerate(spec.directions):
        seq = order if direction == "up" else order[::-1]
        for j in range(n2):
            chains.append([(d * n2 + j) * n1 + i for i in seq])
    segments = spec.chunks or DEFAULT_SEGMENTS
    chunks = []
    per_chain = []
    for chain in chains:
        costs = [_point_cost(spec, p) for p in chain]
        per_chain.append([(chain[a:b], float(sum(costs[a:b])))
                          for a, b in _split_by_cost(costs, segments)])
    waves = max(len(s) for s in per_chain)
    previous = [-1] * len(chains)
    for w in range(waves):
        for c, segs in enumerate(per_chain):
            if w < len(segs):
                ids, cost = segs[w]
                chunk = Chunk(len(chunks), w, ((tuple(ids), True, previous[c]),), cost)
                previous[c] = chunk.id
                chunks.append(chunk)
    return chunks


# --------------------------------------------------------------------------- checkpoints


def checkpoint_dir_for(output: str | os.PathLike[str]) -> str:
    """Where the chunks of a sweep writing ``output`` are checkpointed: ``<output>.parts``."""
    return os.fspath(output) + ".parts"


def _atomic_write(path: str, write) -> None:
    """Atomic write through a binary file handle (``files.atomic_write`` gives a path)."""
    def by_path(tmp):
        with open(tmp, "wb") as fh:
            write(fh)
    atomic_write(path, by_path)


class _Checkpoints:
    """Finished chunks on disk next to the output (parent process only)."""

    FINGERPRINT = "fingerprint.json"

    def __init__(self, directory: str, spec: SweepSpec, n_chunks: int):
        self.dir = directory
        self.meta = {"fingerprint": sweep_fingerprint(spec), "vibroimpact_version": __version__,
                     "sweep_file": spec.source, "chunks": n_chunks}

    def _chunk_path(self, cid: int) -> str:
        return os.path.join(self.dir, f"chunk-{cid:06d}.npz")

    def check(self, resume: bool) -> None:
        """Refuse to mix: an existing directory needs ``resume`` and a matching fingerprint."""
        if not os.path.isdir(self.dir):
            if os.path.exists(self.dir):
                raise ValueError(f"{self.dir}: exists and is not a checkpoint directory")
            return
        meta_path = os.path.join(self.dir, self.FINGERPRINT)
        chunks = [f for f in os.listdir(self.dir) if f.startswith("chunk-")]
        if not os.path.exists(meta_path):
            if chunks:
                raise ValueError(f"{self.dir}: checkpoints without {self.FINGERPRINT}; "
                                 "delete the directory to start over")
            return
        if not resume:
            raise ValueError(f"{self.dir}: checkpoints of an unfinished sweep exist; rerun with "
                             "--resume to continue it, or delete the directory to start over")
        try:
            with open(meta_path, encoding="utf-8") as fh:
                old = json.load(fh)
        except (OSError, ValueError) as err:
            raise ValueError(f"{meta_path}: unreadable ({err}); delete {self.dir} to start over") from None
        if old.get("fingerprint") != self.meta["fingerprint"]:
            why = ("the vibroimpact version differs "
                   f"({old.get('vibroimpact_version')} != {__version__})"
                   if old.get("vibroimpact_version") != __version__
                   else "the sweep file or its base scene changed")
            raise ValueError(f"--resume: {self.dir} was made by a different sweep ({why}; "
                             f"fingerprint {str(old.get('fingerprint'))[:12]} != "
                             f"{self.meta['fingerprint'][:12]}); delete it to start over")
        if old.get("chunks") != self.meta["chunks"]:
            raise ValueError(f"--resume: {self.dir} has a different chunking; delete it to start over")

    def open(self) -> dict[int, dict]:
        """Create the directory (and fingerprint) if needed; return the finished chunks."""
        os.makedirs(self.dir, exist_ok=True)
        meta_path = os.path.join(self.dir, self.FINGERPRINT)
        if not os.path.exists(meta_path):
            text = json.dumps(self.meta, indent=1).encode("utf-8")
            _atomic_write(meta_path, lambda fh: fh.write(text))
        done = {}
        for name in sorted(os.listdir(self.dir)):
            path = os.path.join(self.dir, name)
            if name.startswith(".tmp-"):
                os.remove(path)           # a write that a kill interrupted
            elif name.startswith("chunk-") and name.endswith(".npz"):
                try:
                    cid = int(name[6:-4])
                    with np.load(path, allow_pickle=False) as z:
                        done[cid] = {k: z[k] for k in z.files}
                except (OSError, ValueError) as err:
                    raise ValueError(f"{path}: unreadable checkpoint ({err}); delete it and "
                                     "resume again") from None
        return done

    def save(self, cid: int, arrays: dict) -> None:
        _atomic_write(self._chunk_path(cid), lambda fh: np.savez(fh, **arrays))

    def remove(self) -> None:
        import shutil

        shutil.rmtree(self.dir, ignore_errors=True)


# --------------------------------------------------------------------------- driver


class _Backend:
    """joblib's loky (jobs > 1), in-process (jobs = 1), or dask (scheduler / dask_local)."""

    def __init__(self, jobs: int, scheduler: str | None, dask_local: int | None):
        self.jobs = jobs
        self.scheduler = scheduler
        self.dask_local = dask_local
        self._stack = None

    def __enter__(self):
        import contextlib

        self._stack = contextlib.ExitStack()
        if self.scheduler is None and self.dask_local is None:
            return self
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ValueError("--scheduler/--dask-local need the optional dask extra: "
                             "pip install 'vibroimpact[dask]'") from None
        if self.scheduler is not None:
            try:
                self.client = self._stack.enter_context(Client(self.scheduler))
            except (OSError, TimeoutError, ValueError) as err:
                self._stack.close()
                raise ValueError(f"--scheduler {self.scheduler}: cannot connect ({err})") from None
        else:
            cluster = self._stack.enter_context(LocalCluster(
                n_workers=self.dask_local, threads_per_worker=1, processes=True,
                dashboard_address=None, host="127.0.0.1"))
            self.client = self._stack.enter_context(Client(cluster))
        return self

    def __exit__(self, *exc):
        self._stack.close()
        return False

    def map(self, tasks):
        """Run (core, cid, pieces) tasks; yield results as they finish."""
        import joblib

        if self.scheduler is None and self.dask_local is None:
            if self.jobs == 1:
                for task in tasks:
                    yield _run_chunk(*task)
                return
            with joblib.parallel_config(backend="loky", inner_max_num_threads=1):
                parallel = joblib.Parallel(n_jobs=self.jobs, return_as="generator_unordered",
                                           batch_size=1)
                yield from parallel(joblib.delayed(_run_chunk)(*t) for t in tasks)
            return
        with joblib.parallel_config(backend="dask"):
            parallel = joblib.Parallel(n_jobs=-1, return_as="generator_unordered", batch_size=1)
            yield from parallel(joblib.delayed(_run_chunk)(*t) for t in tasks)


def _start_state(done: dict, chunk: Chunk, piece) -> tuple | None:
    prev = piece[2]
    if prev < 0:
        return None
    r = done[prev]
    if not bool(r["carry_valid"][-1]):
        return None
    return (r["carry_eta"][-1].copy(), r["carry_deta"][-1].copy())


def _warm_kernels(spec: SweepSpec) -> None:
    """Compile (or load) the kernels once in the parent before workers start: a first run on
    a fresh machine then compiles once and the workers load numba's on-disk cache, instead
    of every worker compiling the same code at the same time."""
    scene = point_scene(spec, 0)
    run_model(prepare(scene), scene, 1e-3 * 2.0 * math.pi / scene.forcing.omega
              if scene.forcing.omega > 0 else 1e-3, sample_times=np.zeros(1), energy_audit=False)


def run_sweep(spec: SweepSpec, *, jobs: int = 1, checkpoint_dir: str | None = None,
              resume: bool = False, scheduler: str | None = None, dask_local: int | None = None,
              progress: bool = False):
    """Run a sweep and return its Dataset (bifurcation or timing).

    ``jobs``: local worker processes (joblib/loky; 1 = in this process).  ``scheduler`` /
    ``dask_local``: run on a Dask cluster instead.  ``checkpoint_dir``: write each finished
    chunk there; with ``resume`` the chunks already there are reused (fingerprint checked).
    ``progress``: a tqdm bar on stderr.  The result does not depend on ``jobs`` or the backend
    (apart from ``wall_time``).
    """
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise _fail("--jobs", jobs, "must be an integer >= 1")
    if dask_local is not None and (not isinstance(dask_local, int) or dask_local < 1):
        raise _fail("--dask-local", dask_local, "must be an integer >= 1")
    if scheduler is not None and dask_local is not None:
        raise ValueError("--scheduler and --dask-local cannot be combined")
    chunks = plan_chunks(spec)
    store = None
    if checkpoint_dir is not None:
        store = _Checkpoints(os.fspath(checkpoint_dir), spec, len(chunks))
        store.check(resume)
    core = _Core(dataclasses.replace(spec, text=""), spec.n_modes_max)
    if spec.kind != "timing" and (jobs > 1 or scheduler is not None or dask_local is not None):
        _warm_kernels(spec)
    from tqdm import tqdm

    with _Backend(jobs, scheduler, dask_local) as backend:
        done = store.open() if store is not None else {}
        done = {cid: r for cid, r in done.items() if cid < len(chunks)}
        bar = tqdm(total=spec.n_points, initial=sum(chunks[c].n_points for c in done),
                   unit="pt", disable=not progress, file=sys.stderr, dynamic_ncols=True,
                   desc=os.path.basename(spec.source) if spec.source else "sweep")
        try:
            for wave in sorted({c.wave for c in chunks}):
                todo = sorted((c for c in chunks if c.wave == wave and c.id not in done),
                              key=lambda c: -c.cost)
                tasks = [(core, c.id, tuple((p[0], p[1], _start_state(done, c, p))
                                            for p in c.pieces)) for c in todo]
                for cid, arrays in backend.map(tasks):
                    if store is not None:
                        store.save(cid, arrays)
                    done[cid] = arrays
                    bar.update(chunks[cid].n_points)
        finally:
            bar.close()
    ds = (_timing_dataset if spec.kind == "timing" else _bifurcation_dataset)(spec, done)
    return ds


# --------------------------------------------------------------------------- datasets


def _gather(spec: SweepSpec, done: dict) -> dict:
    """Concatenate the chunk arrays and put every point at its flat id."""
    parts = [done[c] for c in sorted(done)]
    pid = np.concatenate([p["pid"] for p in parts])
    if pid.size != spec.n_points or np.unique(pid).size != pid.size:
        raise RuntimeError("sweep: finished chunks do not cover every point exactly once")
    order = np.argsort(pid)
    out = {}
    for key in parts[0]:
        values = np.concatenate([p[key] for p in parts])
        out[key] = values[order]
    return out


def _status_var(codes, dims):
    import xarray as xr

    names = sorted(STATUS_NAMES)
    return xr.Variable(dims, np.asarray(codes, dtype=np.int8), {
        "long_name": "simulation status",
        "flag_values": np.array(names, dtype=np.int8),
        "flag_meanings": " ".join(STATUS_NAMES[c] for c in names),
        "comment": "; ".join(f"{STATUS_NAMES[c]}: {st.MESSAGES.get(c, 'the point raised an exception (see message)')}"
                             for c in names if c != st.CAPACITY),
    })


def _common_attrs(spec: SweepSpec, title: str) -> dict:
    return dict(
        title=title, kind=spec.kind, vibroimpact_version=__version__,
        sweep_file=os.path.basename(spec.source), sweep_toml=spec.text,
        scene_toml=scene_to_toml(spec.base), fingerprint=sweep_fingerprint(spec),
        Conventions="CF-1.8",
    )


def _var(dims, data, long_name, units="1", **extra):
    import xarray as xr

    return xr.Variable(dims, data, {"long_name": long_name, "units": units, **extra})


def _bifurcation_dataset(spec: SweepSpec, done: dict):
    import xarray as xr

    g = _gather(spec, done)
    nd, n1, n2 = spec.shape
    rec = spec.record_periods
    two_d = len(spec.axes) > 1
    both = spec.continuation == "both"
    names = [a.name for a in spec.axes]
    point_dims = (("direction",) if both else ()) + tuple(names)

    def shaped(values, extra=()):
        a = np.asarray(values).reshape((nd, n2, n1) + tuple(extra))
        a = np.moveaxis(a, 2, 1)            # (nd, n1, n2, ...)
        if not two_d:
            a = a[:, :, 0]
        if not both:
            a = a[0]
        return a

    pdims = point_dims + ("period",)
    mdims = point_dims + ("mode",)
    strobe = shaped(g["strobe"], (rec, 2))
    nm = g["eta_last"].shape[1]
    data = {
        "strobe_w": _var(pdims, strobe[..., 0], "displacement w at the stop x_i at forcing phase zero"),
        "strobe_v": _var(pdims, strobe[..., 1], "velocity dw/dt at the stop x_i at forcing phase zero"),
        "impacts": _var(pdims, shaped(g["impacts"], (rec,)),
                        "impacts in the forcing period starting at this sample",
                        comment="NaN: period not completed (the run stopped earlier)"),
        "max_impact_velocity": _var(pdims, shaped(g["max_impact_velocity"], (rec,)),
                                    "largest pre-impact velocity at x_i in the forcing period",
                                    comment="NaN: no impact in the period, or period not completed"),
        "orbit_period": _var(point_dims, shaped(g["orbit_period"]).astype(np.int16),
                             "smallest repeating period of the stroboscopic modal state, in forcing periods",
                             comment=f"0: none up to min(max_period, record_periods // 2) = "
                                     f"{min(spec.max_period, rec // 2)} within tolerance "
                                     f"{spec.tolerance:g} (quasi-periodic, chaotic, not settled, or "
                                     "the run did not finish)"),
        "orbit_impacts": _var(point_dims, shaped(g["orbit_impacts"]).astype(np.int32),
                              "impacts per orbit period: n of the p/n label",
                              comment="-1 where orbit_period is 0"),
        "orbit_label": _var(point_dims, shaped(np.array(
            [f"{p}/{n}" if p else "" for p, n in zip(g["orbit_period"], g["orbit_impacts"])],
            dtype=object)), "p/n: n impacts per p forcing periods (\"\" if no orbit)", units=""),
        "status": _status_var(shaped(g["status"]), point_dims),
        "message": _var(point_dims, shaped(np.asarray(g["message"], dtype=object)),
                        "status message or error of the point", units=""),
        "wall_time": _var(point_dims, shaped(g["wall_time"]), "wall-clock time of the point", "s"),
        "periods_reached": _var(point_dims, shaped(g["periods_reached"]),
                                "forcing periods simulated (t_reached * omega / 2 pi)"),
        "impacts_total": _var(point_dims, shaped(g["impacts_total"]).astype(np.int64),
                              "impacts in the whole run, transient included"),
        "eta_last": _var(mdims, shaped(g["eta_last"], (nm,)),
                         "modal displacement at the last stroboscopic sample"),
        "eta_dot_last": _var(mdims, shaped(g["eta_dot_last"], (nm,)),
                             "modal velocity at the last stroboscopic sample"),
        "eta_final": _var(mdims, shaped(g["eta_final"], (nm,)),
                          "modal displacement at the end of the run (t_reached)"),
        "eta_dot_final": _var(mdims, shaped(g["eta_dot_final"], (nm,)),
                              "modal velocity at the end of the run (t_reached)"),
    }
    coords = {}
    for axis in spec.axes:
        values = np.array(axis.values, dtype=object if not axis.numeric else None)
        coords[axis.name] = (axis.name, values, {"long_name": axis.path, "units": "1" if axis.numeric else ""})
    coords["period"] = ("period", np.arange(spec.transient_periods, spec.transient_periods + rec),
                        {"long_name": "forcing period index k of the sample at t = k 2 pi / omega",
                         "units": "1"})
    coords["mode"] = ("mode", np.arange(1, nm + 1), {"long_name": "mode number j"})
    if both:
        coords["direction"] = ("direction", np.array(["up", "down"], dtype=object),
                               {"long_name": "continuation direction"})
    attrs = _common_attrs(spec, "vibroimpact bifurcation sweep")
    attrs.update(
        parameter=spec.axes[0].path, parameter2=spec.axes[1].path if two_d else "",
        continuation=spec.continuation, transient_periods=spec.transient_periods,
        record_periods=rec, max_period=spec.max_period, tolerance=spec.tolerance,
        points=spec.n_points,
        statuses=", ".join(f"{STATUS_NAMES[c]} {int(np.sum(g['status'] == c))}"
                           for c in sorted(STATUS_NAMES) if np.any(g["status"] == c)),
    )
    return xr.Dataset(data, coords=coords, attrs=attrs)


TIMING_VARIABLES = {
    "impacts": ("impacts in the run (impacts_total of the warm-up run)",
                "-1: no such case (beyond the method's ladder) or the run raised"),
    "steps": ("steps of the run (certified steps for exact/scan, accepted steps for rk4/dopri5)",
              "-1: no such case or the run raised"),
    "rejected_steps": ("steps rejected by the dopri5 error control (0 for other methods)",
                       "-1: no such case or the run raised"),
    "error": ("max |w(x_i, t) - w_exact(x_i, t)| against the exact method (same law and modes)",
              "over {samples} evenly spaced times in [0, t_end]"),
    "impact_time_error": ("max over the exact impacts of the distance to the nearest impact of "
                          "the case", "inf: the case found no impact and exact found some; "
                          "penalty law: contact start times"),
    "missed_impacts": ("exact impact count minus the case's impact count",
                       "> 0: impacts the method missed (e.g. scan stepping over a grazing "
                       "impact); < 0: extra impacts"),
    "state_error": ("max over matched impacts of |v+ - v+_exact| / max |v-_exact|",
                    "v-/v+: velocity at x_i before/after the impact (penalty: contact entry/exit); "
                    "matched impacts: mutual nearest neighbours in time; NaN without a match"),
    "energy_error": ("|E_final - E_final_exact| / max(E_initial, E_final_exact)",
                     "E: modal energy plus the penalty spring's stored energy, at t_end"),
}


def _timing_dataset(spec: SweepSpec, done: dict):
    import xarray as xr

    g = _gather(spec, done)
    laws, methods, modes = (a.values for a in spec.axes)
    nl, nm, nk, ns = len(laws), len(methods), len(modes), spec.n_settings

    def shaped(values, extra=()):
        a = np.asarray(values).reshape((nl, nk, nm, ns) + tuple(extra))
        return np.moveaxis(a, 2, 1)         # (law, method, modes, setting, ...)

    dims = ("law", "method", "modes", "setting")
    wall = shaped(g["wall_time"], (spec.repeats,))
    absent = shaped(g["status"]) == NO_SETTING
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN cells: no such case
            median = np.nanmedian(wall, axis=-1) if wall.size else np.zeros(wall.shape[:-1])
    median = np.where(absent, np.nan, median)
    nan_note = ("NaN: no such case (beyond the method's ladder), or the case or the exact "
                "reference did not reach t_end with status ok")
    data = {
        "wall_time": _var(dims + ("repeat",), wall, "wall-clock time of one run (prepare + run), "
                          "warm, no samples, no energy audit", "s"),
        "wall_time_median": _var(dims, median, "median wall-clock time over the repeats", "s"),
    }
    for name, (long_name, comment) in TIMING_VARIABLES.items():
        values = shaped(g[name])
        comment = comment.format(samples=spec.error_samples)
        if values.dtype.kind == "f":
            comment = f"{comment}; {nan_note}"
        data[name] = _var(dims, values, long_name, comment=comment)
    statuses = dict(TIMING_STATUS_NAMES)
    names = sorted(statuses)
    data["status"] = xr.Variable(dims, shaped(g["status"]).astype(np.int8), {
        "long_name": "simulation status of the case",
        "flag_values": np.array(names, dtype=np.int8),
        "flag_meanings": " ".join(statuses[c] for c in names),
        "comment": "; ".join(
            f"{statuses[c]}: " + ("the method's ladder has no rung here (no such case)"
                                  if c == NO_SETTING else st.MESSAGES.get(
                                      c, "the case raised an exception (see message)"))
            for c in names if c != st.CAPACITY)})
    data["message"] = _var(dims, shaped(np.asarray(g["message"], dtype=object)),
                           "status message of the case", units="")
    value = np.full((nm, ns), np.nan)
    described = np.full((nm, ns), "", dtype=object)
    key = np.full(nm, "", dtype=object)
    for c, method in enumerate(methods):
        s = _method_settings(spec, method)
        key[c] = s.key
        for r in range(s.rungs):
            described[c, r] = s.describe(r)
            if s.key:
                value[c, r] = float(s.values[r])
    data["setting_name"] = _var(("method",), key, "solver key of the method's ladder "
                                "(sweep.settings)", units="", comment="'': no ladder")
    data["setting_value"] = _var(("method", "setting"), value, "value of the ladder's solver "
                                 "key at this rung", comment="NaN: no ladder, or beyond it")
    data["solver_settings"] = _var(("method", "setting"), described, "solver overrides of the "
                                   "case (sweep.settings)", units="",
                                   comment="'': the base scene's solver")
    coords = {
        "law": ("law", np.array(laws, dtype=object), {"long_name": "obstacle.law"}),
        "method": ("method", np.array(methods, dtype=object), {"long_name": "solver.method"}),
        "modes": ("modes", np.array(modes, dtype=np.int64), {"long_name": "beam.modes"}),
        "setting": ("setting", np.arange(ns), {"long_name": "rung of the method's settings "
                                               "ladder (sweep.settings; 0 = its first value)"}),
        "repeat": ("repeat", np.arange(spec.repeats), {"long_name": "timed repetition"}),
    }
    attrs = _common_attrs(spec, "vibroimpact timing sweep")
    attrs.update(t_end=spec.base.solver.t_end, repeats=spec.repeats, reference_method="exact",
                 skipped="; ".join(spec.skipped), error_samples=spec.error_samples,
                 settings="; ".join(f"{m}: {_method_settings(spec, m).text()}"
                                    for m in methods if m in dict(spec.settings)))
    return xr.Dataset(data, coords=coords, attrs=attrs)


def write_sweep(ds, path: str | os.PathLike[str], complevel: int = 4) -> None:
    """Write a sweep Dataset as compressed netCDF4, atomically (temp file, then rename)."""
    from .io import write_netcdf

    ds = ds.copy()
    for name, var in ds.variables.items():
        if var.dtype.kind in "fiub":
            var.encoding = {"zlib": True, "complevel": complevel, "shuffle": True}
        else:
            var.encoding = {}
    write_netcdf(ds, path)
