"""Continuation files: a base scene (inline tables or ``scene = "file.toml"``, as in sweep
files) and a ``[continuation]`` table.  Every bad value is a one-line ``ValueError`` naming
the field, raised before any work starts.

    [continuation]
    parameter = "forcing.omega"   # a real-valued field of [beam], [obstacle] or [forcing]
    start = 15.79                 # where the branch starts (the scene's units)
    stop = 17.77                  # where it heads; it ends on leaving [start, stop]
    period = 1                    # p: the orbit's period in forcing periods
    state = [[...], [...]]        # optional: eta and deta at forcing phase 0 (scene modes),
                                  # or one list [eta..., deta...]; default: a brute-force run
    step = 0.05                   # optional: the first arclength step (default |stop-start|/50)
    max_points = 400              # optional: the most points on the branch
    switch = "period_doubling"    # optional: also follow the doubled orbit from the first
                                  # located period doubling (``vibroimpact continue`` writes
                                  # it beside the branch, BRANCH_period{2p}.nc)
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .. import scene as _sc
from ..scene import Scene, with_value
from ..sweep.spec import SCENE_TABLES, base_scene, check_keys, check_top_keys, fail

CONTINUATION_KEYS = ("parameter", "start", "stop", "period", "state", "step", "max_points",
                     "switch")
SWITCH_KINDS = ("period_doubling",)
"""Special points a branch can be switched at (``switch``)."""
PARAMETER_TABLES = ("beam", "obstacle", "forcing")
"""Tables whose real-valued fields a periodic orbit depends on (solver, initial and output
settings do not change the orbit)."""
MAX_POINTS = 100_000
DEFAULT_MAX_POINTS = 400
MAX_PERIOD = 1000


@dataclass(frozen=True)
class ContinuationSpec:
    """A validated continuation: the base scene, the parameter's dotted ``parameter`` path,
    ``start`` and ``stop`` (scene units), the orbit's ``period`` p, the starting ``state``
    ((eta, deta) over the scene's modes, or None: a brute-force run at ``start``), the first
    arclength ``step``, ``max_points`` and ``switch`` (the special kind whose first located
    point starts a second branch, or "")."""

    base: Scene
    parameter: str
    start: float
    stop: float
    period: int = 1
    state: tuple | None = None
    step: float = 0.0
    max_points: int = DEFAULT_MAX_POINTS
    switch: str = ""
    text: str = ""
    source: str = "<continuation>"

    def scene_at(self, value: float) -> Scene:
        """The base scene with the parameter at ``value``."""
        return with_value(self.base, self.parameter, float(value))


def continuation_from_dict(data: Mapping, *, text: str = "", source: str = "<continuation>",
                           base_dir: str = ".") -> ContinuationSpec:
    """Validate a parsed continuation file (see the module docstring)."""
    if not isinstance(data, Mapping):
        raise ValueError("continuation file: must be a TOML table")
    check_top_keys(data, ("scene", "continuation", *SCENE_TABLES))
    base = base_scene(data, base_dir)
    table = data.get("continuation")
    if not isinstance(table, Mapping):
        raise ValueError("continuation: missing [continuation] table (parameter, start, stop, "
                         "period)" if table is None else
                         f"continuation = {_sc._show(table)}: must be a table")
    return continuation_spec(base, text=text, source=source, **table)


def continuation_spec(base: Scene, text: str = "", source: str = "<continuation>",
                      **table) -> ContinuationSpec:
    """Validate the ``[continuation]`` settings (as keywords) against the base scene."""
    check_keys(table, CONTINUATION_KEYS, "continuation")
    for key in ("parameter", "start", "stop", "period"):
        if key not in table:
            raise ValueError(f"continuation.{key}: missing (give parameter, start, stop and "
                             "period)")
    path = _parameter(table["parameter"])
    start = _sc._number("continuation.start", table["start"])
    stop = _sc._number("continuation.stop", table["stop"])
    if stop == start:
        raise fail("continuation.stop", stop, "must differ from continuation.start")
    if not math.isfinite(stop - start):
        raise fail("continuation.stop", stop, "stop - start overflows; choose a smaller range")
    for key, value in (("start", start), ("stop", stop)):
        try:
            scene = with_value(base, path, value)
        except ValueError as err:
            raise ValueError(f"continuation.{key}: {err}") from None
        if not scene.forcing.omega > 0.0:
            raise fail(f"continuation.{key}" if path == "forcing.omega" else "forcing.omega",
                       scene.forcing.omega, "must be > 0 along a continuation (a periodic "
                       "orbit needs a forcing period)")
        if scene.obstacle.law == "penalty" or scene.solver.method != "exact":
            raise fail("obstacle.law" if scene.obstacle.law == "penalty" else "solver.method",
                       scene.obstacle.law if scene.obstacle.law == "penalty"
                       else scene.solver.method,
                       "continuation supports the impulse and collocation laws with the exact "
                       "method (the shooting system of periodic_orbit)")
    period = _sc._integer("continuation.period", table["period"], lo=1, hi=MAX_PERIOD)
    step = _sc._number("continuation.step", table.get("step", abs(stop - start) / 50.0),
                       lo=0.0, lo_open=True)
    max_points = _sc._integer("continuation.max_points",
                              table.get("max_points", DEFAULT_MAX_POINTS), lo=2, hi=MAX_POINTS)
    state = _state(table.get("state"), base.beam.modes)
    switch = (_sc._choice("continuation.switch", table["switch"], SWITCH_KINDS)
              if "switch" in table else "")
    return ContinuationSpec(base=base, parameter=path, start=start, stop=stop, period=period,
                            state=state, step=step, max_points=max_points, switch=switch,
                            text=text, source=source)


def _parameter(path) -> str:
    """A real-valued field of a table the orbit depends on (checked like a sweep axis)."""
    if not isinstance(path, str):
        raise fail("continuation.parameter", path,
                   "must be a dotted path string like 'forcing.omega'")
    if path not in _sc.valid_paths():
        try:
            with_value(Scene(), path, None)     # the scene layer's "did you mean" message
        except ValueError as err:
            raise ValueError(f"continuation.parameter: {err}") from None
    table, key = path.split(".")
    real = [p for p in _sc.valid_paths() if p.split(".")[0] in PARAMETER_TABLES
            and type(getattr(_sc._TABLE_CLASSES[p.split(".")[0]](), p.split(".")[1])) is float]
    if path not in real:
        raise fail("continuation.parameter", path,
                   f"must be a real-valued field the periodic orbit depends on (allowed: "
                   f"{', '.join(real)})")
    return path


def _state(value, modes: int):
    """(eta, deta) from [[eta...], [deta...]] or [eta..., deta...] (one value per mode)."""
    if value is None:
        return None
    rule = (f"must be [[eta_1 ... eta_{modes}], [deta_1 ... deta_{modes}]] or one list of "
            f"{2 * modes} numbers (the modal state at forcing phase 0, one value per scene mode)")
    if not isinstance(value, list):
        raise fail("continuation.state", value, rule)
    if len(value) == 2 and all(isinstance(v, list) for v in value):
        rows = value
    elif len(value) == 2 * modes and not any(isinstance(v, list) for v in value):
        rows = [value[:modes], value[modes:]]
    else:
        raise fail("continuation.state", value, rule)
    out = []
    for r, (name, row) in enumerate(zip(("eta", "deta"), rows)):
        if len(row) != modes:
            raise fail("continuation.state", value, rule)
        out.append(np.array([_sc._number(f"continuation.state[{r}][{i}]", v)
                             for i, v in enumerate(row)]))
    return tuple(out)


def load_continuation(path: str | os.PathLike[str]) -> ContinuationSpec:
    """Read and validate a continuation file; errors are ``ValueError`` starting with its name."""
    name = os.fspath(path)
    text, data = _sc._read_toml(path, "continuation")
    try:
        return continuation_from_dict(data, text=text, source=name,
                                      base_dir=os.path.dirname(os.path.abspath(name)))
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None
