"""Scene layer: frozen, validated descriptions of one simulation.

A :class:`Scene` groups six tables -- beam, obstacle, forcing, initial, solver and
output -- each a frozen dataclass that validates and cleans its own fields in
``__post_init__``; rules that span tables live in :meth:`Scene.__post_init__`.  So a
``Scene`` can never exist in an invalid state, whether it was read from TOML
(:func:`load_scene`), built from a dict (:func:`scene_from_dict`), constructed in Python
or modified with :func:`with_value`.

Every problem raises :class:`ValueError` with a one-line message that names the dotted
field, shows the bad value and says what is allowed, e.g.
``obstacle.restitution = 1.5: must be a number in [0, 1]``.

The model (dimensionless): pinned-pinned Euler-Bernoulli beam, modes
``phi_j(x) = sqrt(2) sin(j pi x)``, ``omega_j = (j pi)^2``, a rigid stop at ``w(x_i) = 1``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .modal import NODE_TOL, mode_shapes

try:
    import tomllib
except ImportError:  # pragma: no cover - Python < 3.11
    import tomli as tomllib

__all__ = [
    "LAWS", "METHODS", "BOUNDARIES", "TABLES", "Beam", "Obstacle", "Forcing", "Initial",
    "Solver", "Output", "Scene", "load_scene", "scene_from_dict", "scene_to_dict",
    "scene_to_toml", "flatten_scene", "with_value", "valid_paths", "initial_penetration",
    "FREE_FIELDS", "with_trusted_values",
]

LAWS = ("impulse", "collocation", "penalty")
"""Impact laws."""
METHODS = ("exact", "rk4", "dopri5", "scan")
"""Time-integration methods."""
EXACT_METHODS = ("exact", "scan")
"""Methods that use the closed-form propagators (linear laws only)."""
INTEGRATOR_METHODS = ("rk4", "dopri5")
"""Generic time integrators (every law, nonlinear contact included)."""
RK4_STABILITY = 2.8
"""Largest dt * omega_max accepted for rk4 (its stability interval on the imaginary axis is
2 sqrt(2) = 2.83)."""
MAX_STIFFNESS = 1e18
MAX_EXPONENT = 4.0
BOUNDARIES = ("pinned-pinned",)
"""Boundary conditions with closed-form modes."""

MAX_MODES = 2_000
"""Upper bound on beam.modes: a scene's held-beam (sticking) eigenproblem costs O(modes^3)
to build (0.4 s at 200 modes, ~4 s at 1600, minutes beyond), and every step O(modes)."""
MAX_SAMPLES = 10_000_000
"""Upper bound on solver.t_end / output.sample_dt: every sample stores the full modal state."""
MAX_SAMPLE_VALUES = 200_000_000
"""Upper bound on samples x 2 x beam.modes: the sampled history's floats (1.6 GB)."""
POINT_SEPARATION = 1e-12
"""Collocation points closer than this (to each other or to obstacle.x) count as equal."""
MAX_CONDITION = 1e12
"""Largest acceptable condition number of the collocation matrix."""
PENETRATION_SLACK = 1e-12
"""Initial w(x_i, 0) may exceed the stop by this much (round-off in the initial shape)."""
MAX_COUNT = 10**15
"""Upper bound on solver.max_impacts and solver.max_steps: the kernels count in int64/float64."""


# --------------------------------------------------------------------------- helpers


def _show(value: Any, limit: int = 8) -> str:
    """Render a value for an error message: plain floats/ints, lists capped at ``limit``.

    Integers of more than 30 digits are abbreviated (``99999...99 (400 digits)``).
    """
    if isinstance(value, bool | np.bool_):
        return repr(bool(value))
    if isinstance(value, numbers.Integral):
        n = int(value)
        if abs(n) < 10**30:
            return repr(n)
        sign = "-" if n < 0 else ""
        try:
            digits = str(abs(n))
        except ValueError:  # beyond sys.get_int_max_str_digits()
            return f"{sign}<integer of about {int(n.bit_length() * 0.30103) + 1} digits>"
        return f"{sign}{digits[:5]}...{digits[-2:]} ({len(digits)} digits)"
    if isinstance(value, numbers.Real):
        return repr(float(value))
    if isinstance(value, list | tuple | np.ndarray):
        items = [_show(v) for v in list(value)[:limit]]
        if len(value) > limit:
            items.append(f"... ({len(value)} values)")
        return "[" + ", ".join(items) + "]"
    return repr(value)


def _name(key: Any) -> str:
    """A table, key or path name for a message: as written if plain, else quoted.

    Names with line breaks, control characters or surrounding blanks are shown by ``repr``,
    so a message stays on one line and shows exactly what the file says.
    """
    if isinstance(key, str) and key and key.isprintable() and key == key.strip():
        return key
    return repr(key)


def _fail(field_name: str, value: Any, rule: str) -> ValueError:
    """Build the standard error ``<field> = <value>: <rule>`` (``<field> is not set: <rule>``
    for an absent value, never a Python ``None``)."""
    if value is None:
        return ValueError(f"{field_name} is not set: {rule}")
    return ValueError(f"{field_name} = {_show(value)}: {rule}")


def _suggest(word: str, options: list[str] | tuple[str, ...]) -> str:
    """Return ``"; did you mean 'x'?"`` for the closest option, or ``""`` if none is close."""
    close = difflib.get_close_matches(str(word), list(options), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _fmt(bound: float) -> str:
    """Format an interval bound compactly (0, 1, 1e-12, 0.001)."""
    return f"{bound:g}"


def _interval(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    """Describe the allowed range, e.g. ``"a number in [0, 1)"`` or ``"a finite number > 0"``."""
    if lo is not None and hi is not None:
        left, right = "(" if lo_open else "[", ")" if hi_open else "]"
        return f"a number in {left}{_fmt(lo)}, {_fmt(hi)}{right}"
    if lo is not None:
        return f"a finite number {'>' if lo_open else '>='} {_fmt(lo)}"
    if hi is not None:
        return f"a finite number {'<' if hi_open else '<='} {_fmt(hi)}"
    return "a finite number"


def _number(
    field_name: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """Validate a finite real number in an optional interval and return it as ``float``.

    Integers are accepted and converted; booleans, strings, nan and inf are rejected.
    """
    rule = "must be " + _interval(lo, hi, lo_open, hi_open)
    if isinstance(value, bool | np.bool_):
        raise _fail(field_name, value, rule + " (booleans are not numbers)")
    if not isinstance(value, numbers.Real):
        raise _fail(field_name, value, rule)
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        raise _fail(field_name, value, rule) from None
    if not math.isfinite(x):
        raise _fail(field_name, value, rule)
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise _fail(field_name, value, rule)
    if hi is not None and (x > hi or (hi_open and x == hi)):
        raise _fail(field_name, value, rule)
    return x


def _optional_number(field_name: str, value: Any, **bounds: Any) -> float | None:
    """Like :func:`_number`, but ``None`` (meaning "not set") passes through."""
    return None if value is None else _number(field_name, value, **bounds)


def _integer(
    field_name: str, value: Any, lo: int, hi: int | None = None, why: str = ""
) -> int:
    """Validate an integer ``>= lo`` (and ``<= hi``, explained by ``why``); return ``int``.

    Floats such as ``4.0`` and booleans are rejected: a count given as a float is
    usually a typo (``1e6``) and ``True`` is not a count.
    """
    rule = f"must be an integer >= {lo}"
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise _fail(field_name, value, rule)
    n = int(value)
    if n < lo:
        raise _fail(field_name, value, rule)
    if hi is not None and n > hi:
        raise _fail(field_name, value, f"must be an integer <= {hi}" + (f" ({why})" if why else ""))
    return n


def _floats(field_name: str, value: Any, **bounds: Any) -> tuple[float, ...]:
    """Validate a list of numbers (list, tuple or 1-D array) and return a tuple of floats.

    Each element is checked with :func:`_number` under ``field[i]`` and ``bounds``.
    """
    if isinstance(value, np.ndarray) and value.ndim != 1:
        raise _fail(field_name, value, "must be a flat list of numbers")
    if not isinstance(value, list | tuple | np.ndarray):
        raise _fail(field_name, value, "must be a list of numbers")
    return tuple(_number(f"{field_name}[{i}]", v, **bounds) for i, v in enumerate(value))


def _optional_floats(field_name: str, value: Any, **bounds: Any) -> tuple[float, ...] | None:
    """Like :func:`_floats`, but ``None`` (meaning "not given") passes through."""
    return None if value is None else _floats(field_name, value, **bounds)


def _flag(field_name: str, value: Any) -> bool:
    """A true/false switch: only booleans (TOML true/false)."""
    if not isinstance(value, bool | np.bool_):
        raise _fail(field_name, value, "must be true or false")
    return bool(value)


ALIASES = {
    "rk45": ("dopri5", "scipy's RK45 is the Dormand-Prince 5(4) pair, here 'dopri5'"),
    "ode45": ("dopri5", "MATLAB's ode45 is the Dormand-Prince 5(4) pair, here 'dopri5'"),
    "dop853": ("dopri5", "the adaptive Dormand-Prince method here is the 5(4) pair, 'dopri5'"),
    "closed-form": ("exact", "the closed-form solution between events is 'exact'"),
    "analytic": ("exact", "the closed-form solution between events is 'exact'"),
    "restitution": ("impulse", "the coefficient-of-restitution law is 'impulse'"),
    "spring": ("penalty", "the contact spring is 'penalty'"),
}
"""Names a user from MATLAB, scipy or the literature may try -> (ours, why)."""


def _choice(field_name: str, value: Any, allowed: tuple[str, ...]) -> str:
    """Validate a name from ``allowed``; an unknown name gets a did-you-mean suggestion."""
    kind = field_name.rsplit(".", 1)[-1]
    listing = f"(allowed: {', '.join(allowed)})"
    if not isinstance(value, str):
        raise _fail(field_name, value, f"must be a string {listing}")
    if value not in allowed:
        hint = ALIASES.get(value.lower())
        if hint is not None and hint[0] in allowed:
            raise _fail(field_name, value, f"unknown {kind}; {hint[1]} {listing}")
        raise _fail(field_name, value, f"unknown {kind}{_suggest(value, allowed)} {listing}")
    return value


def _check(obj: Any, name: str, validator: Any, **kwargs: Any) -> None:
    """Validate ``obj.name`` with ``validator``; store the cleaned value on the frozen ``obj``."""
    cleaned = validator(f"{obj._table}.{name}", getattr(obj, name), **kwargs)
    object.__setattr__(obj, name, cleaned)


# --------------------------------------------------------------------------- tables


@dataclass(frozen=True)
class Beam:
    """The beam: number of retained modes, boundary conditions, modal damping ratio."""

    _table: ClassVar[str] = "beam"
    modes: int = 4
    boundary: str = "pinned-pinned"
    damping: float = 0.0

    def __post_init__(self) -> None:
        _check(self, "modes", _integer, lo=1, hi=MAX_MODES,
               why="impact maps and propagators cost O(modes^2) memory and time")
        _check(self, "boundary", _choice, allowed=BOUNDARIES)
        _check(self, "damping", _number, lo=0.0, hi=1.0, hi_open=True)


@dataclass(frozen=True)
class Obstacle:
    """The rigid stop at ``x`` and the impact law used to hit it.

    ``restitution`` is used by impulse and collocation, ``points`` by collocation only
    (``modes - 1`` collocation points); ``stiffness``, ``exponent`` and ``contact_damping``
    by penalty only: the contact force at penetration d = w(x_i) - 1 > 0 is
    ``stiffness * d**exponent * (1 + contact_damping * d')`` (Hertz for exponent 3/2,
    Hunt-Crossley for contact_damping > 0; linear, exponent 1 and no damping, by default).
    """

    _table: ClassVar[str] = "obstacle"
    x: float = 0.5
    law: str = "impulse"
    restitution: float = 1.0
    points: tuple[float, ...] = ()
    stiffness: float = 1e12
    exponent: float = 1.0
    contact_damping: float = 0.0

    @property
    def nonlinear(self) -> bool:
        """A penalty law without a closed form (Hertz exponent or Hunt-Crossley damping)."""
        return self.law == "penalty" and (self.exponent != 1.0 or self.contact_damping != 0.0)

    def __post_init__(self) -> None:
        _check(self, "x", _number, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        if min(self.x, 1.0 - self.x) < NODE_TOL:
            raise _fail("obstacle.x", self.x,
                        f"must be at least {_fmt(NODE_TOL)} from the supports 0 and 1 (closer, "
                        "every mode shape vanishes there and the stop can never be reached)")
        _check(self, "law", _choice, allowed=LAWS)
        _check(self, "restitution", _number, lo=0.0, hi=1.0)
        _check(self, "stiffness", _number, lo=0.0, hi=MAX_STIFFNESS, lo_open=True)
        _check(self, "exponent", _number, lo=1.0, hi=MAX_EXPONENT)
        _check(self, "contact_damping", _number, lo=0.0)
        if self.law == "collocation":
            _check(self, "points", _floats, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
            self._check_collocation_points()
        else:  # ignored by other laws, but still must be clean numbers
            _check(self, "points", _floats)

    def _check_collocation_points(self) -> None:
        """Points must be distinct and away from the stop (which is a row of its own)."""
        for i, p in enumerate(self.points):
            if abs(p - self.x) <= POINT_SEPARATION:
                raise _fail(f"obstacle.points[{i}]", p,
                            f"coincides with obstacle.x = {_show(self.x)} "
                            "(the stop is already a row of the collocation matrix)")
        order = np.argsort(self.points)
        for a, b in zip(order[:-1], order[1:]):
            if self.points[b] - self.points[a] <= POINT_SEPARATION:
                raise _fail("obstacle.points", self.points,
                            f"points[{a}] = {_show(self.points[a])} and "
                            f"points[{b}] = {_show(self.points[b])} coincide "
                            f"(must be distinct, more than {_fmt(POINT_SEPARATION)} apart)")


@dataclass(frozen=True)
class Forcing:
    """Harmonic point force ``amplitude * sin(omega * t)`` at ``x``; zero amplitude = none."""

    _table: ClassVar[str] = "forcing"
    amplitude: float = 0.0
    x: float = 0.5
    omega: float = 0.0

    def __post_init__(self) -> None:
        _check(self, "amplitude", _number)
        _check(self, "x", _number, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        _check(self, "omega", _number, lo=0.0)


@dataclass(frozen=True)
class Initial:
    """Initial state: sine-series coefficients of ``w(x, 0)`` and ``w_t(x, 0)``, or modal ones.

    ``displacement = [a_1, a_2, ...]`` means ``w(x, 0) = sum_k a_k sin(k pi x)`` (any
    length); ``modal_displacement`` gives ``eta_j(0)`` directly and must have ``beam.modes``
    values.  The same holds for the velocities.  Each kind is given one way, not both.
    """

    _table: ClassVar[str] = "initial"
    displacement: tuple[float, ...] = ()
    velocity: tuple[float, ...] = ()
    modal_displacement: tuple[float, ...] | None = None
    modal_velocity: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        _check(self, "displacement", _floats)
        _check(self, "velocity", _floats)
        _check(self, "modal_displacement", _optional_floats)
        _check(self, "modal_velocity", _optional_floats)
        for kind in ("displacement", "velocity"):
            if getattr(self, kind) and getattr(self, f"modal_{kind}") is not None:
                raise ValueError(
                    f"initial.{kind} and initial.modal_{kind} cannot be combined: "
                    f"give the initial {kind} one way only")


@dataclass(frozen=True)
class Solver:
    """Time integration: method, horizon, work limits and tolerances."""

    _table: ClassVar[str] = "solver"
    method: str = "exact"
    t_end: float = 10.0
    max_impacts: int = 1_000_000
    max_steps: int = 100_000_000
    penetration_tol: float = 1e-12
    time_rtol: float = 1e-15
    chatter_velocity_tol: float = 1e-9
    grazing_window: float = 1e-2
    """Approaches closer than this to the stop are walked with steps that locate their
    maximum (the grazing margin); farther ones may be stepped over by amplitude bounds."""
    dt: float | None = None
    """Fixed step of rk4 and scan (required by them, ignored by exact and dopri5)."""
    rtol: float = 1e-6
    """dopri5: relative tolerance of the local error."""
    atol: float = 1e-9
    """dopri5: absolute tolerance of the local error."""
    max_step: float | None = None
    """dopri5: largest step (none: unlimited)."""
    energy_audit: bool = True
    """Integrate the work of the force and the damping dissipation (in closed form on each
    flight/held/contact segment for exact and scan) so that energy_residual is an
    independent check; costs ~10-20 % in forced or damped scenes, so sweeps turn it off."""

    def __post_init__(self) -> None:
        _check(self, "method", _choice, allowed=METHODS)
        _check(self, "t_end", _number, lo=0.0, lo_open=True)
        _check(self, "max_impacts", _integer, lo=1, hi=MAX_COUNT)
        _check(self, "max_steps", _integer, lo=1, hi=MAX_COUNT)
        _check(self, "penetration_tol", _number, lo=0.0, hi=1e-3, lo_open=True, hi_open=True)
        _check(self, "time_rtol", _number, lo=1e-16, hi=1e-3)
        _check(self, "chatter_velocity_tol", _number, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        _check(self, "grazing_window", _number, lo=0.0, hi=2.0)
        _check(self, "energy_audit", _flag)
        _check(self, "dt", _optional_number, lo=0.0, lo_open=True)
        _check(self, "rtol", _number, lo=1e-15, hi=1.0, hi_open=True)
        _check(self, "atol", _number, lo=0.0, lo_open=True)
        _check(self, "max_step", _optional_number, lo=0.0, lo_open=True)
        if self.method in ("rk4", "scan") and self.dt is None:
            raise _fail("solver.dt", None, f"solver.method = \"{self.method}\" needs it (its "
                        "fixed step); set solver.dt > 0")


@dataclass(frozen=True)
class Output:
    """What to record: ``sample_dt`` = time-history sampling step (None: impacts only)."""

    _table: ClassVar[str] = "output"
    sample_dt: float | None = None

    def __post_init__(self) -> None:
        _check(self, "sample_dt", _optional_number, lo=0.0, lo_open=True)


@dataclass(frozen=True)
class Scene:
    """One complete, validated simulation scene; checks the rules that span tables."""

    beam: Beam = field(default_factory=Beam)
    obstacle: Obstacle = field(default_factory=Obstacle)
    forcing: Forcing = field(default_factory=Forcing)
    initial: Initial = field(default_factory=Initial)
    solver: Solver = field(default_factory=Solver)
    output: Output = field(default_factory=Output)

    def __post_init__(self) -> None:
        for name, cls in _TABLE_CLASSES.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise _fail(name, value, f"must be a {cls.__name__} (the [{name}] table)")
        self._check_modal_lengths()
        if self.obstacle.law == "collocation":
            self._check_collocation_matrix()
        self._check_sample_count()
        self._check_penetration()
        self._check_method_for_law()
        if self.solver.method == "rk4":
            self._check_rk4_step()

    def _check_method_for_law(self) -> None:
        """Closed-form methods need linear phases: Hertz and Hunt-Crossley contact do not have one."""
        if self.solver.method in EXACT_METHODS and self.obstacle.nonlinear:
            ob = self.obstacle
            what = (f"obstacle.exponent = {_show(ob.exponent)}" if ob.exponent != 1.0
                    else f"obstacle.contact_damping = {_show(ob.contact_damping)}")
            raise ValueError(
                f"solver.method = \"{self.solver.method}\" cannot simulate {what}: a nonlinear "
                f"contact (Hertz exponent != 1 or Hunt-Crossley damping) has no closed form; use "
                f"solver.method = \"rk4\" or \"dopri5\"")

    def highest_frequency(self) -> float:
        """Largest |eigenvalue| of the retained modes' linear phases (flight and, for the
        penalty law, linear contact: omega_N^2 + K U bounds the stiffened spectrum)."""
        n = self.beam.modes
        w2 = (n * math.pi) ** 4
        if self.obstacle.law == "penalty":
            u = float(np.sum(mode_shapes(self.obstacle.x, n) ** 2))
            w2 += self.obstacle.stiffness * u
        return math.sqrt(w2)

    def _check_rk4_step(self) -> None:
        """RK4 is unstable beyond dt * omega_max ~ 2.8: refuse such a step, say which is stable."""
        w = self.highest_frequency()
        dt = self.solver.dt
        if dt * w > RK4_STABILITY:
            what = ("the highest mode" if self.obstacle.law != "penalty"
                    else "the stiffest contact mode, sqrt(omega_N^2 + stiffness * U),")
            raise _fail("solver.dt", dt,
                        f"is beyond the rk4 stability limit: dt * omega_max = {dt * w:.3g} > "
                        f"{RK4_STABILITY} with omega_max = {w:.6g} for {what} "
                        f"(beam.modes = {self.beam.modes}); the largest stable dt is "
                        f"{RK4_STABILITY / w:.6g}")

    def _check_modal_lengths(self) -> None:
        """Modal initial states give one value per retained mode."""
        modes = self.beam.modes
        for kind in ("modal_displacement", "modal_velocity"):
            values = getattr(self.initial, kind)
            if values is not None and len(values) != modes:
                raise _fail(f"initial.{kind}", values,
                            f"must have exactly beam.modes = {modes} values (got {len(values)})")

    def _check_collocation_matrix(self) -> None:
        """Collocation needs ``modes - 1`` points and a well-conditioned matrix Phi.

        Rows of Phi are the mode shapes at the points and at the stop (Eq. 13-16); the
        impact map inverts Phi, so a near-singular Phi would make the map meaningless.
        """
        points, modes = self.obstacle.points, self.beam.modes
        if len(points) != modes - 1:
            expected = "no points" if modes == 1 else f"exactly {modes - 1} points"
            raise _fail("obstacle.points", points,
                        f"collocation with beam.modes = {modes} needs {expected} "
                        f"(modes - 1), got {len(points)}")
        phi = mode_shapes(np.array([*points, self.obstacle.x]), modes)
        cond = float(np.linalg.cond(phi))
        if not math.isfinite(cond) or cond > MAX_CONDITION:
            raise _fail("obstacle.points", points,
                        "the collocation matrix (mode shapes at the points and at obstacle.x) "
                        f"is singular or ill-conditioned (condition number {cond:.3g} > "
                        f"{_fmt(MAX_CONDITION)}); choose points farther apart and from 0 and 1")

    def _check_sample_count(self) -> None:
        """A sampled time history must fit in memory."""
        dt = self.output.sample_dt
        if dt is None:
            return
        samples = self.solver.t_end / dt
        if samples > MAX_SAMPLES:
            raise _fail("output.sample_dt", dt,
                        f"solver.t_end / output.sample_dt = {samples:.3g} samples "
                        f"exceeds {MAX_SAMPLES} (memory: each sample stores the modal state); "
                        "use a larger sample_dt or a shorter t_end")
        values = samples * 2 * self.beam.modes
        if values > MAX_SAMPLE_VALUES:
            raise _fail("output.sample_dt", dt,
                        f"solver.t_end / output.sample_dt = {samples:.3g} samples x "
                        f"2 beam.modes = {values:.3g} stored values exceeds {MAX_SAMPLE_VALUES:.3g} "
                        "(memory); use a larger sample_dt, a shorter t_end or fewer modes")

    def _check_penetration(self) -> None:
        """The beam may touch but not penetrate the stop at t = 0."""
        w, source = _initial_stop_displacement(self)
        if not math.isfinite(w):
            raise ValueError(
                f"{source}: w(x_i={_show(self.obstacle.x)}, 0) = {w!r} is not finite "
                "(the initial displacement overflows; use smaller values)")
        if w > 1.0 + PENETRATION_SLACK:
            raise ValueError(
                f"{source}: w(x_i={_show(self.obstacle.x)}, 0) = {w:.15g} penetrates the stop "
                "(w must be <= 1 at t = 0)")


_TABLE_CLASSES: dict[str, type] = {
    "beam": Beam, "obstacle": Obstacle, "forcing": Forcing,
    "initial": Initial, "solver": Solver, "output": Output,
}
TABLES = tuple(_TABLE_CLASSES)
"""Table names of a scene file, in file order."""


def _initial_stop_displacement(scene: Scene) -> tuple[float, str]:
    """Return ``w(x_i, 0)`` and the name of the initial field it came from."""
    x = scene.obstacle.x
    init = scene.initial
    with np.errstate(over="ignore", invalid="ignore"):  # huge values: inf/nan, reported by the caller
        if init.modal_displacement is not None:
            eta = np.asarray(init.modal_displacement, float)
            w = float(mode_shapes(x, len(eta)) @ eta) if eta.size else 0.0
            return w, "initial.modal_displacement"
        a = np.asarray(init.displacement, float)
        k = np.arange(1, a.size + 1)
        return float(np.sin(k * np.pi * x) @ a), "initial.displacement"


def initial_penetration(scene: Scene) -> float:
    """Initial gap function ``g = w(x_i, 0) - 1`` (<= 0 for a valid scene, up to 1e-12)."""
    return _initial_stop_displacement(scene)[0] - 1.0


# --------------------------------------------------------------------------- dicts and TOML


def _keys(cls: type) -> list[str]:
    """Field names of a table class, in declaration order."""
    return [f.name for f in dataclasses.fields(cls)]


def _build(data: Any) -> Scene:
    """Turn a nested mapping into a :class:`Scene`, rejecting unknown tables and keys."""
    if not isinstance(data, Mapping):
        raise ValueError(f"scene = {_show(data)}: must be a table of tables "
                         f"(allowed tables: {', '.join(TABLES)})")
    tables = {}
    for name, content in data.items():
        if name not in _TABLE_CLASSES:
            raise ValueError(f"{_name(name)}: unknown table{_suggest(name, TABLES)} "
                             f"(allowed: {', '.join(TABLES)})")
        cls = _TABLE_CLASSES[name]
        keys = _keys(cls)
        if not isinstance(content, Mapping):
            raise _fail(name, content, f"must be a table ([{name}] with keys {', '.join(keys)})")
        for key in content:
            if key not in keys:
                raise ValueError(f"{name}.{_name(key)}: unknown key{_suggest(key, keys)} "
                                 f"(allowed: {', '.join(keys)})")
        tables[name] = cls(**content)
    return Scene(**tables)


def scene_from_dict(data: Mapping[str, Any], source: str | None = None) -> Scene:
    """Build a validated :class:`Scene` from ``{"beam": {...}, ...}``; absent tables = defaults.

    ``source`` (e.g. a file name) prefixes every error message.
    """
    try:
        return _build(data)
    except ValueError as err:
        if source is None:
            raise
        raise ValueError(f"{source}: {err}") from None


def _read_toml(path: str | os.PathLike[str], what: str = "scene") -> tuple[str, dict[str, Any]]:
    """Read a TOML file: ``(text, data)``; any problem is a one-line ``ValueError``
    starting with the file name (``what`` names the kind of file in "not found").
    """
    name = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise ValueError(f"{name}: {what} file not found") from None
    except OSError as err:
        raise ValueError(f"{name}: cannot read {what} file ({err.strerror or err})") from None
    except ValueError as err:  # a path with a NUL character
        raise ValueError(f"{_name(name)}: cannot read {what} file ({err})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{name}: not a UTF-8 text file (byte {err.start})") from None
    try:
        return text, tomllib.loads(text)
    except ValueError as err:  # TOMLDecodeError, or an integer too long to convert
        raise ValueError(f"{name}: invalid TOML: {err}") from None
    except RecursionError:
        raise ValueError(f"{name}: invalid TOML: arrays or tables nested too deeply") from None


def load_scene(path: str | os.PathLike[str]) -> Scene:
    """Read a TOML scene file; any problem is a ``ValueError`` starting with the file name."""
    _, data = _read_toml(path, "scene")
    if isinstance(data.get("sweep"), Mapping) or "kind" in data:
        raise ValueError(f"{os.fspath(path)}: is a sweep file (it has a [sweep] table), not a "
                         "scene: run it with 'vibroimpact sweep FILE -o OUT.nc' "
                         "(vibroimpact.load_sweep from Python)")
    return scene_from_dict(data, source=os.fspath(path))


def _plain(value: Any) -> Any:
    """Tuples become lists so the dict is plain (JSON/TOML-like) data."""
    return list(value) if isinstance(value, tuple) else value


def scene_to_dict(scene: Scene) -> dict[str, dict[str, Any]]:
    """Nested plain dict of every field (lists, not tuples; ``None`` omitted).

    ``scene_from_dict(scene_to_dict(s)) == s`` exactly.
    """
    return {
        name: {
            f.name: _plain(getattr(table, f.name))
            for f in dataclasses.fields(table)
            if getattr(table, f.name) is not None
        }
        for name, table in ((n, getattr(scene, n)) for n in TABLES)
    }


def _toml_string(s: str) -> str:
    """TOML basic string with the escapes TOML requires (quotes, backslash, controls)."""
    out = []
    for ch in s:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_value(value: Any) -> str:
    """TOML text for a scalar, string or list; floats via ``repr`` so they round-trip exactly."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):  # unreachable for a valid scene; TOML spells them so
            return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def scene_to_toml(scene: Scene) -> str:
    """TOML text of :func:`scene_to_dict`; ``load_scene`` of it gives back an equal scene."""
    blocks = []
    for name, table in scene_to_dict(scene).items():
        lines = [f"[{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
        blocks.append("\n".join(lines) + "\n")
    return "\n".join(blocks)


# --------------------------------------------------------------------------- dotted paths


def valid_paths() -> list[str]:
    """Every dotted parameter path, e.g. ``"beam.modes"``, in file order."""
    return [f"{name}.{key}" for name, cls in _TABLE_CLASSES.items() for key in _keys(cls)]


def flatten_scene(scene: Scene) -> dict[str, object]:
    """``{"beam.modes": 4, "obstacle.points": [...], ...}`` for every field; ``None`` omitted."""
    return {f"{name}.{key}": value
            for name, table in scene_to_dict(scene).items() for key, value in table.items()}


FREE_FIELDS = frozenset({
    "beam.damping", "obstacle.restitution", "forcing.amplitude", "forcing.x", "forcing.omega",
    "solver.max_impacts", "solver.max_steps", "solver.penetration_tol", "solver.time_rtol",
    "solver.chatter_velocity_tol", "solver.grazing_window", "solver.energy_audit",
    "solver.rtol", "solver.atol", "solver.max_step",
})
"""Fields whose rules read the field alone, so a sweep checks such an axis once per value
(``tests/test_stream.py`` checks each on scenes that differ in every other table)."""


def with_trusted_values(scene: Scene, values: Mapping[str, Any]) -> Scene:
    """A copy of ``scene`` with the fields at the dotted paths set, *without* validation: for
    values known valid together (a sweep's axes, checked once per value; a few microseconds
    where ``with_value`` validates the whole scene again)."""
    if not values:
        return scene
    return trusted_values_builder(scene, tuple(values))(tuple(values.values()))


def trusted_values_builder(scene: Scene, paths: tuple[str, ...]):
    """``with_trusted_values(scene, dict(zip(paths, values)))`` as a function of ``values``:
    the paths split and grouped by table once, for the many points of a sweep."""
    groups: dict = {}
    for k, path in enumerate(paths):
        name, key = path.split(".")
        groups.setdefault(name, []).append((key, k))
    plan = tuple((name, getattr(scene, name), tuple(keys)) for name, keys in groups.items())

    def build(values: tuple) -> Scene:
        out = _unchecked_copy(scene)
        for name, table, keys in plan:
            copy = _unchecked_copy(table)
            for key, k in keys:
                object.__setattr__(copy, key, values[k])
            object.__setattr__(out, name, copy)
        return out

    return build


def _unchecked_copy(obj):
    copy = object.__new__(type(obj))      # a frozen dataclass, without __post_init__
    copy.__dict__.update(obj.__dict__)
    return copy


def with_value(scene: Scene, path: str, value: Any) -> Scene:
    """Return a validated copy of ``scene`` with the field at dotted ``path`` set to ``value``.

    An unknown path is a ``ValueError`` that suggests the closest valid path and lists all.
    """
    paths = valid_paths()
    if not isinstance(path, str) or path not in paths:
        last = str(path).rsplit(".", 1)[-1]
        same_key = [p for p in paths if p.endswith("." + last)]
        hint = (f"; did you mean {' or '.join(map(repr, same_key))}?" if same_key
                else _suggest(str(path), paths))
        raise ValueError(f"{_name(path)}: unknown parameter path{hint} (valid: {', '.join(paths)})")
    name, key = path.split(".")
    table = dataclasses.replace(getattr(scene, name), **{key: value})
    return dataclasses.replace(scene, **{name: table})
