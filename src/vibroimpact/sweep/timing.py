"""Timing sweeps: their spec (laws x methods x modes, each method's settings ladder) and the
scene of each case (law, modes, method, rung) and of its exact reference."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

from .. import scene as _sc
from ..scene import Scene
from .spec import STATUS_NAMES, Axis, SweepSpec, check_keys, fail, parse_chunks

TIMING_KEYS = ("laws", "methods", "modes", "repeats", "error_samples", "chunks", "settings")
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


@dataclass(frozen=True)
class TimingSpec(SweepSpec):
    """A timing sweep: axes (law, method, modes), resolved when the file was loaded against
    what the base scene can run; ``settings`` holds ((method, MethodSettings), ...) from
    ``[sweep.settings]``."""

    kind: ClassVar[str] = "timing"
    repeats: int = 5
    error_samples: int = 1000
    skipped: tuple[str, ...] = ()
    settings: tuple = ()

    @property
    def shape(self) -> tuple[int, ...]:
        """Point grid: (laws, modes); each point runs every method and rung."""
        return (len(self.axes[0].values), len(self.axes[2].values))

    @property
    def n_settings(self) -> int:
        """Length of the setting dimension (the longest ladder, 1 without ladders)."""
        return max([self.method_settings(m).rungs for m in self.axes[1].values] or [1])

    @property
    def n_modes_max(self) -> int:
        return max(self.axes[2].values)

    def method_settings(self, method: str) -> MethodSettings:
        return dict(self.settings).get(method, MethodSettings())


def _setting_text(v) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return repr(v) if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else str(v)
    return f"{v:g}"


# --------------------------------------------------------------------------- cases


def _case_scene(spec: TimingSpec, law: str, modes: int, method: str, overrides: dict) -> Scene:
    """The base scene with (modes, law, method, solver overrides), validated once as a whole
    (setting the fields one by one could pass through invalid scenes, e.g. rk4 without dt)."""
    b = spec.base
    return dataclasses.replace(
        b, beam=dataclasses.replace(b.beam, modes=modes),
        obstacle=dataclasses.replace(b.obstacle, law=law),
        solver=dataclasses.replace(b.solver, method=method, **overrides))


def timing_scene(spec: TimingSpec, law: str, modes: int, method: str, rung: int = 0) -> Scene:
    """Scene of the timing case (law, modes, method, setting rung)."""
    return _case_scene(spec, law, modes, method, spec.method_settings(method).overrides(rung))


def reference_scene(spec: TimingSpec, law: str, modes: int) -> Scene:
    """The exact reference of (law, modes): method exact with the scalar ``settings.exact``."""
    return _case_scene(spec, law, modes, "exact", dict(spec.method_settings("exact").fixed))


def _case_label(law, modes, method, settings: MethodSettings | None = None, rung: int = 0) -> str:
    label = f"sweep case law = {law!r}, modes = {modes}, method = {method!r}"
    if settings is not None and settings.key:
        label += (f", sweep.settings.{method}.{settings.key}[{rung}] = "
                  f"{_sc._show(settings.values[rung])}")
    return label


# --------------------------------------------------------------------------- parsing


def parse_timing(table: Mapping, base: Scene, text: str, source: str) -> TimingSpec:
    """Validate the ``[sweep]`` table of a timing sweep; every case's scene is built here.

    Default laws and methods are those the base scene can run (the others are named in
    ``skipped``); laws and methods the file names must run, or the file is refused.
    """
    check_keys(table, TIMING_KEYS, "sweep")
    skipped = []
    laws = _names(table, "laws", _sc.LAWS)
    given_methods = table.get("methods")
    methods = _names(table, "methods", _sc.METHODS)
    settings = _settings_table(table, methods if given_methods is not None else None)
    _drop_fixed_step_methods(methods, settings, base, given_methods, skipped)
    modes = table.get("modes", [base.beam.modes])
    if not isinstance(modes, list) or not modes:
        raise fail("sweep.modes", modes, "must be a non-empty list of integers >= 1")
    modes = [_sc._integer(f"sweep.modes[{i}]", m, lo=1, hi=_sc.MAX_MODES) for i, m in enumerate(modes)]
    if len(set(modes)) != len(modes):
        raise fail("sweep.modes", modes, "values must be distinct")
    repeats = _sc._integer("sweep.repeats", table.get("repeats", 5), lo=1, hi=10_000)
    samples = _sc._integer("sweep.error_samples", table.get("error_samples", 1000), lo=2, hi=10_000_000)
    spec = TimingSpec(base=base, text=text, source=source, axes=_axes(laws, methods, modes),
                      repeats=repeats, error_samples=samples, chunks=parse_chunks(table),
                      settings=tuple((m, settings[m]) for m in methods if m in settings))
    if table.get("laws") is None:       # default laws: only those the base scene can run
        laws = _runnable_laws(spec, laws, modes, skipped)
    for law in laws:                    # the exact reference of every (law, modes)
        for m in modes:
            try:
                reference_scene(spec, law, m)
            except ValueError as err:
                raise ValueError(f"{_case_label(law, m, 'exact')} (the exact reference of the "
                                 f"errors): {err}") from None
    if given_methods is None:           # default methods: drop those the base scene cannot run
        methods = _runnable_methods(spec, laws, methods, modes, settings, skipped)
    spec = dataclasses.replace(spec, axes=_axes(laws, methods, modes), skipped=tuple(skipped))
    _check_cases(spec)
    return spec


def _axes(laws, methods, modes) -> tuple[Axis, ...]:
    return (Axis("obstacle.law", "law", tuple(laws)), Axis("solver.method", "solver", tuple(methods)),
            Axis("beam.modes", "modes", tuple(modes)))


def _names(table: Mapping, key: str, known: tuple[str, ...]) -> list[str]:
    """``sweep.laws`` / ``sweep.methods``: the listed names (known, once each), or all."""
    given = table.get(key)
    if given is None:
        return list(known)
    if not isinstance(given, list) or not given:
        raise fail(f"sweep.{key}", given, f"must be a non-empty list (known: {', '.join(known)})")
    out = []
    for i, n in enumerate(given):
        _sc._choice(f"sweep.{key}[{i}]", n, known)
        if n in out:
            raise fail(f"sweep.{key}", given, f"{n!r} is listed twice")
        out.append(n)
    return out


def _drop_fixed_step_methods(methods: list, settings: dict, base: Scene, given_methods,
                             skipped: list) -> None:
    """rk4 and scan need solver.dt: without one, a default method is skipped, a listed one
    refused."""
    def has_dt(method):
        s = settings.get(method)
        return base.solver.dt is not None or (s is not None and ("dt" in dict(s.fixed)
                                                                 or s.key == "dt"))

    for method in list(methods):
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


def _runnable_laws(spec: TimingSpec, laws: list, modes: list, skipped: list) -> list:
    runnable = []
    for law in laws:
        try:
            for m in modes:
                reference_scene(spec, law, m)
            runnable.append(law)
        except ValueError as err:
            skipped.append(f"law {law} (cannot run from the base scene: {err})")
    if not runnable:
        raise ValueError(f"sweep.laws: no law can run from the base scene ({skipped[-1]})")
    return runnable


def _runnable_methods(spec: TimingSpec, laws: list, methods: list, modes: list, settings: dict,
                      skipped: list) -> list:
    runnable = []
    for method in methods:
        if method in settings:          # the user's own settings: their errors are reported
            runnable.append(method)
            continue
        try:
            for law in laws:
                for m in modes:
                    timing_scene(spec, law, m, method)
            runnable.append(method)
        except ValueError as err:
            skipped.append(f"method {method} (cannot run from the base scene: {err})")
    if not runnable:
        raise ValueError(f"sweep.methods: no method can run from the base scene ({skipped[-1]})")
    return runnable


def _check_cases(spec: TimingSpec) -> None:
    laws, methods, modes = (a.values for a in spec.axes)
    for law in laws:
        for m in modes:
            for method in methods:
                s = spec.method_settings(method)
                for rung in range(s.rungs):
                    try:
                        timing_scene(spec, law, m, method, rung)
                    except ValueError as err:
                        raise ValueError(f"{_case_label(law, m, method, s, rung)}: {err}") from None


def _solver_setting_keys() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(_sc.Solver) if f.name not in SETTINGS_FORBIDDEN)


def _settings_table(table: Mapping, methods_given: list | None) -> dict[str, MethodSettings]:
    """Validate ``[sweep.settings]``: method -> MethodSettings (methods checked later)."""
    raw = table.get("settings")
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise fail("sweep.settings", raw, "must be a table of method = { solver key = value "
                   "or [ladder values] } (e.g. dopri5 = { rtol = [1e-6, 1e-9] })")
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
            raise fail(where, entry, "must be a table of solver keys, e.g. "
                       f"{method} = {{ dt = [1e-3, 5e-4] }}")
        out[method] = _method_entry(entry, where)
    return out


def _method_entry(entry: Mapping, where: str) -> MethodSettings:
    """One method's ``{ key = value, key = [ladder] }``: at most one key may be a list."""
    keys = _solver_setting_keys()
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
                raise fail(f"{where}.{k}", v, f"only one key of a method may be a list (the "
                           f"ladder), and {where}.{key} is one already")
            if not v:
                raise fail(f"{where}.{k}", v, "a ladder must be a non-empty list of numbers")
            for i, x in enumerate(v):
                if isinstance(x, bool) or not isinstance(x, (int, float)):
                    raise fail(f"{where}.{k}[{i}]", x, "a ladder value must be a number")
            if len(set(v)) != len(v):
                raise fail(f"{where}.{k}", v, "ladder values must be distinct")
            key, values = k, tuple(v)
        else:
            fixed.append((k, v))
    return MethodSettings(fixed=tuple(fixed), key=key, values=values)
