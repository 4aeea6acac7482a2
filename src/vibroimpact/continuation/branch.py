"""Pseudo-arclength continuation of a periodic orbit with a fixed impact sequence.

The unknowns are z = (u, lambda): the shooting unknowns u of ``engine.orbits`` (the state
after each impact and its time; the phase-0 state for an orbit without impacts) and the
parameter.  The residual's derivatives in u are exact (flight transitions and vector field);
its derivative in lambda is a central finite difference of the residual (the scene, and so
the Model, changes with lambda).  Each step predicts along the unit tangent t (the null
vector of [G_u | G_lambda]) and corrects by Newton on G(z) = 0, t . (z - z_pred) = 0; the
step grows after easy corrections and shrinks after failed or hard ones, so the branch is
followed around folds.

Between two accepted points the test functions are compared, and each special point is
located by bisection along the branch (points at arclength sigma on the previous tangent,
corrected onto the branch): ``fold`` (lambda's tangent component changes sign; a real
multiplier passes +1), ``period_doubling`` (det(J + I): a real multiplier passes -1),
``neimark_sacker`` (a complex pair crosses |mu| = 1), and ``grazing`` (the smallest flight
clearance or the smallest impact velocity reaches 0).  Grazing ends the branch (the map has
a square-root singularity there and the impact sequence changes), as does leaving the
interval [start, stop].
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..engine import orbits
from ..engine.model import prepare
from ..engine.orbits import PeriodicOrbit
from .spec import ContinuationSpec

FD_STEP = 1e-6
"""Relative step of the central difference of the residual in the parameter."""
MAX_CORRECTOR = 8
EASY = 4
"""A corrector converging in at most EASY iterations grows the next step."""
GROW, SHRINK = 1.5, 0.5
MAX_STEP = 100.0
MIN_STEP = 1e-7
"""The step stays within [MIN_STEP, MAX_STEP] x ``step``; below, the branch ends."""
MIN_ALIGNMENT = 0.8
"""Consecutive tangents must have t_k . t_{k+1} >= this (else the step may have jumped
branches: it is retried shorter)."""
LOCATE_TOL = 1e-13
"""Bisection stops when the arclength bracket is below LOCATE_TOL x (1 + |z|)."""
MAX_BISECTIONS = 100
LOCATED = 1e-6
"""A special point is located when its test function is below LOCATED x its larger value
at the two bracketing points."""
LOCATE_ITERATIONS = 30
"""Corrector iterations allowed while locating (near a branch point Newton is slow)."""
REAL = 1e-9
"""A multiplier is real when |Im mu| <= REAL x |mu|."""
GRAZING_DETAIL = {
    "clearance": "a flight's smallest clearance reaches zero (a new impact appears)",
    "velocity": "an impact velocity reaches zero (an impact disappears)",
}
DETAILS = {
    "fold": "a real multiplier passes +1 (the branch turns back in the parameter)",
    "period_doubling": "a real multiplier passes -1",
    "neimark_sacker": "a complex pair of multipliers crosses the unit circle",
    **{name: f"{name} grazing: {text}" for name, text in GRAZING_DETAIL.items()},
    "rejoin": "the orbit's two halves meet: it rejoins the orbit of half its period at that "
              "orbit's period doubling",
}
ENDS = ("bound", "rejoin", *GRAZING_DETAIL)
"""Events that end a branch."""
MODE_SHAPING = ("obstacle.x", "forcing.x")
"""Parameters that change which modes the engine can drop: their branches keep every mode."""
KINDS = ("fold", "period_doubling", "neimark_sacker", "grazing")


@dataclass
class Point:
    """One point of the branch: z = (u, lambda), unit tangent t, the orbit and its tests."""

    z: np.ndarray
    t: np.ndarray
    orbit: PeriodicOrbit
    velocity: float
    clearance: float
    iterations: int
    arclength: float = 0.0
    label: str = ""
    halves: np.ndarray | None = None
    """On a branch switched onto at a period doubling: the difference of the states after
    corresponding impacts of the orbit's two halves (zero where it is the orbit doubled from,
    traversed twice); None elsewhere."""

    @property
    def value(self) -> float:
        return float(self.z[-1])


@dataclass
class Special:
    kind: str
    detail: str
    point: Point
    test: float


@dataclass
class Branch:
    points: list = field(default_factory=list)
    specials: list = field(default_factory=list)
    end_reason: str = ""
    impacts: int = 0
    modes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


class ShootingSystem:
    """G(u, lambda) of one impact sequence (m impacts per p-period orbit) over the parameter."""

    def __init__(self, spec: ContinuationSpec, m: int, reduce: bool, doubled: bool = False):
        self.spec, self.m, self.reduce, self.doubled = spec, m, reduce, doubled
        self._models = {}

    def model(self, value: float):
        """(scene, Model) at parameter ``value``, the last few kept."""
        if value not in self._models:
            if len(self._models) > 16:
                self._models.pop(next(iter(self._models)))
            scene = self.spec.scene_at(value)
            self._models[value] = (scene, prepare(scene, reduce=self.reduce))
        return self._models[value]

    def span(self, value: float) -> float:
        return self.spec.period * 2.0 * math.pi / self.model(value)[0].forcing.omega

    def residual(self, z: np.ndarray, jacobian: bool = True):
        """G(z) and [G_u | G_lambda] (G_lambda by central differences)."""
        value = float(z[-1])
        model = self.model(value)[1]
        r, ju = orbits.shooting_residual(model, z[:-1], self.m, self.span(value), jacobian)
        if not jacobian:
            return r, None
        h = FD_STEP * max(1.0, abs(value))
        plus, minus = value + h, value - h
        rp = orbits.shooting_residual(self.model(plus)[1], z[:-1], self.m, self.span(plus), False)[0]
        rm = orbits.shooting_residual(self.model(minus)[1], z[:-1], self.m, self.span(minus),
                                      False)[0]
        return r, np.column_stack([ju, (rp - rm) / (plus - minus)])

    def ordered(self, z: np.ndarray) -> bool:
        """The impact times keep their order within one orbit (the sequence is unchanged)."""
        if self.m == 0:
            return True
        u = z[:-1]
        size = u.size // self.m
        times = u[size - 1::size]
        return bool(np.all(np.diff(times) > 0.0) and times[-1] < times[0] + self.span(z[-1]))

    def tests(self, z: np.ndarray):
        """(smallest impact velocity, smallest flight clearance) at z."""
        model = self.model(float(z[-1]))[1]
        span = self.span(float(z[-1]))
        v = orbits.impact_velocities(model, z[:-1], self.m, span)
        return (float(np.min(v, initial=math.inf)),
                orbits.flight_clearance(model, z[:-1], self.m, span))

    def halves(self, z: np.ndarray):
        """A doubled system's difference of the states after impact k and impact k + m/2
        (the first half of the orbit against the second); None unless ``doubled``."""
        if not self.doubled:
            return None
        size = (z.size - 1) // self.m
        u = z[:-1].reshape(self.m, size)[:, :-1]
        return (u[:self.m // 2] - u[self.m // 2:]).ravel()

    def orbit(self, z: np.ndarray, iterations=0, residual=0.0) -> PeriodicOrbit:
        scene, model = self.model(float(z[-1]))
        return orbits.orbit_from_unknowns(model, scene, self.spec.period, z[:-1], self.m,
                                          iterations, residual)


def tangent(jac: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """The unit null vector of [G_u | G_lambda] oriented along ``previous``."""
    a = np.vstack([jac, previous[None, :]])
    rhs = np.zeros(a.shape[0])
    rhs[-1] = 1.0
    t = np.linalg.solve(a, rhs)
    t /= np.linalg.norm(t)
    return t if t @ previous >= 0.0 else -t


def correct(system: ShootingSystem, predicted: np.ndarray, normal: np.ndarray,
            max_iterations: int = MAX_CORRECTOR):
    """Newton on G(z) = 0, normal . (z - predicted) = 0; (z, iterations, jac) or None
    (jac: [G_u | G_lambda] at the last iterate, |dz| <= 1e-9 (1 + |z|) from z)."""
    z = predicted.copy()
    for it in range(1, max_iterations + 1):
        try:
            with np.errstate(invalid="ignore", over="ignore"):   # a wild iterate: None below
                r, jac = system.residual(z)
        except ValueError:           # the parameter left the scene's allowed range
            return None
        if not np.all(np.isfinite(r)) or not np.all(np.isfinite(jac)):
            return None
        scale = 1.0 + float(np.max(np.abs(z)))
        a = np.vstack([jac, normal[None, :]])
        rhs = -np.append(r, normal @ (z - predicted))
        try:
            dz = np.linalg.solve(a, rhs)
        except np.linalg.LinAlgError:
            return None
        z = z + dz
        if (float(np.max(np.abs(r))) <= orbits.NEWTON_TOL * scale
                and float(np.max(np.abs(dz))) <= 1e-9 * scale):
            return (z, it, jac) if system.ordered(z) else None
    return None


def make_point(system: ShootingSystem, z, jac, previous_t, iterations, arclength) -> Point:
    t = tangent(jac, previous_t)
    velocity, clearance = system.tests(z)
    return Point(z=z, t=t, orbit=system.orbit(z, iterations), velocity=velocity,
                 clearance=clearance, iterations=iterations, arclength=arclength,
                 halves=system.halves(z))


def _ns_test(point: Point) -> float:
    mu = point.orbit.multipliers
    complex_ = np.abs(mu.imag) > REAL * np.abs(mu)
    if not np.any(complex_):
        return math.nan
    mod = np.abs(mu[complex_])
    return float(mod[np.argmin(np.abs(mod - 1.0))] - 1.0)


def _pd_test(point: Point) -> float:
    jac = point.orbit.jacobian
    if not np.all(np.isfinite(jac)):
        return math.nan
    return float(np.linalg.det(jac + np.eye(jac.shape[0])))


TESTS = {
    "fold": lambda p: float(p.t[-1]),
    "period_doubling": _pd_test,
    "neimark_sacker": _ns_test,
    "velocity": lambda p: p.velocity,
    "clearance": lambda p: p.clearance if math.isfinite(p.clearance) else 1.0,
}
"""The test function of each event: it changes sign at the special point."""


def events_between(a: Point, b: Point, lo: float, hi: float):
    """The events whose test functions change sign from a to b: names, in TESTS order, and
    'bound' when b left [lo, hi]."""
    found = []
    if a.velocity > 0.0 and b.velocity <= 0.0:
        found.append("velocity")
    if a.clearance > 0.0 and b.clearance <= 0.0:
        found.append("clearance")
    if a.t[-1] * b.t[-1] < 0.0:
        found.append("fold")
    for name in ("period_doubling", "neimark_sacker"):
        fa, fb = TESTS[name](a), TESTS[name](b)
        if math.isfinite(fa) and math.isfinite(fb) and fa * fb < 0.0:
            found.append(name)
    if a.halves is not None and float(a.halves @ b.halves) < 0.0:
        found = [f for f in found if f != "fold"]   # the extremum of lambda where it rejoins
        found.append("rejoin")
    if not lo <= b.value <= hi:
        found.append("bound")
    return found


def locate(system: ShootingSystem, a: Point, b: Point, test):
    """The point between a and b (consecutive branch points) where ``test`` changes sign,
    by bracketing along the branch: the points at arclength sigma in [0, sigma_b] are
    corrected from a.z + sigma a.t on the plane normal to a.t, and the bracket shrinks by
    false position with the Illinois modification (bisection where it would leave the
    bracket) until it, or the last move, is below LOCATE_TOL.  Returns (point, test value)
    or (None, nan)."""
    lo, hi = 0.0, float(a.t @ (b.z - a.z))
    f_lo, f_hi = test(a), test(b)
    scale = max(abs(f_lo), abs(f_hi))
    tol = LOCATE_TOL * (1.0 + float(np.max(np.abs(a.z))))
    best, f_best, kept, previous = None, math.nan, 0, math.nan
    for _ in range(MAX_BISECTIONS):
        mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        out = correct(system, a.z + mid * a.t, a.t, LOCATE_ITERATIONS)
        if out is None:
            mid = 0.5 * (lo + hi)          # e.g. beside a branch point: try the middle
            out = correct(system, a.z + mid * a.t, a.t, LOCATE_ITERATIONS)
            if out is None:
                break
        z, its, jac = out
        best = make_point(system, z, jac, a.t, its, a.arclength + mid)
        f_best = test(best)
        if not math.isfinite(f_best) or f_best == 0.0 or abs(mid - previous) <= tol:
            break
        previous = mid
        if np.sign(f_best) == np.sign(f_lo):
            lo, f_lo = mid, f_best
            f_hi *= 0.5 if kept == 1 else 1.0     # the same end kept twice: halve its value
            kept = 1
        else:
            hi, f_hi = mid, f_best
            f_lo *= 0.5 if kept == -1 else 1.0
            kept = -1
        if hi - lo <= tol:
            break
    if best is None or not abs(f_best) <= LOCATED * scale:
        return None, f_best                 # e.g. the corrector slid onto a crossing branch
    return best, f_best


def starting_point(spec: ContinuationSpec) -> tuple[ShootingSystem, Point]:
    """The shooting system of the orbit at ``start`` (shot from ``spec.state`` or a
    brute-force run) and its first point, the tangent pointing towards ``stop``."""
    scene = spec.scene_at(spec.start)
    orbit = orbits.periodic_orbit(scene, period=spec.period, guess=spec.state)
    if not orbit.converged:
        raise ValueError(f"continuation.{'state' if spec.state is not None else 'start'}: no "
                         f"period-{spec.period} orbit found from "
                         f"{'the given state' if spec.state is not None else 'a brute-force run'}"
                         f" at {spec.parameter} = {spec.start:g} (Newton residual "
                         f"{orbit.residual:.3g}); give a state on the orbit")
    reduce = (spec.parameter not in MODE_SHAPING
              and np.array_equal(orbit.modes, prepare(scene).active))
    system = ShootingSystem(spec, orbit.impact_times.size, reduce)
    model = system.model(spec.start)[1]
    z = np.append(orbits.shooting_unknowns(model, scene, orbit), spec.start)
    direction = np.zeros(z.size)
    direction[-1] = math.copysign(1.0, spec.stop - spec.start)
    out = correct(system, z, direction)
    if out is None:
        raise ValueError(f"continuation.start: the orbit at {spec.parameter} = {spec.start:g} "
                         "does not satisfy its own shooting equations")
    z, its, jac = out
    point = make_point(system, z, jac, direction, its, 0.0)
    if point.velocity <= 0.0 or point.clearance <= 0.0:
        raise ValueError(f"continuation.start: the period-{spec.period} orbit at "
                         f"{spec.parameter} = {spec.start:g} is grazing (impact velocity "
                         f"{point.velocity:.3g}, clearance {point.clearance:.3g})")
    return system, point


def follow(spec: ContinuationSpec) -> Branch:
    """Continue the spec's orbit from ``start`` towards ``stop`` (see the module docstring)."""
    return trace(spec, *starting_point(spec))


def trace(spec: ContinuationSpec, system: ShootingSystem, point: Point) -> Branch:
    """The branch of ``system`` from its first ``point`` along ``point.t`` (the loop of
    ``follow``; ``continuation.switch`` starts it on a doubled branch)."""
    lo, hi = sorted((spec.start, spec.stop))
    branch = Branch(points=[point], impacts=system.m,
                    modes=system.model(spec.start)[1].active.copy())
    ds = spec.step
    while len(branch.points) < spec.max_points:
        out = correct(system, point.z + ds * point.t, point.t)
        new = None
        if out is not None:
            z, its, jac = out
            new = make_point(system, z, jac, point.t, its, point.arclength + ds)
            if new.t @ point.t < MIN_ALIGNMENT or its > MAX_CORRECTOR - 2:
                new = None
        if new is None:
            ds *= SHRINK
            if ds < MIN_STEP * spec.step:
                branch.end_reason = (f"step too small: the corrector failed near "
                                     f"{spec.parameter} = {point.value:.10g}")
                return branch
            continue
        if _handle_events(system, branch, point, new, lo, hi):
            return branch
        branch.points.append(new)
        point = new
        if its <= EASY:
            ds = min(ds * GROW, MAX_STEP * spec.step)
    branch.end_reason = f"max_points: {spec.max_points} points"
    return branch


def _handle_events(system, branch: Branch, a: Point, b: Point, lo, hi) -> bool:
    """Locate the events between a and b and record them in arclength order; True when one
    of them ends the branch (grazing, leaving [lo, hi], or an event that cannot be located
    with no located end before it)."""
    located, lost = [], []
    for name in events_between(a, b, lo, hi):
        if name == "bound":
            bound = hi if b.value > hi else lo
            test = (lambda p, bound=bound: p.value - bound)
        elif name == "rejoin":
            test = (lambda p: float(p.halves @ a.halves))
        else:
            test = TESTS[name]
        p, value = locate(system, a, b, test)
        if p is not None and name == "rejoin":
            p = rejoin_point(system, p)
        if p is None:
            lost.append(name)
        else:
            located.append((p.arclength, name, p, value))
    if lost and not any(e[1] in ENDS for e in located):
        branch.end_reason = _lost(system.spec, lost[0], a, b)
        return True
    for _, name, p, value in sorted(located, key=lambda e: e[0]):
        branch.points.append(p)
        if name == "bound":
            spec = system.spec
            at_stop = math.isclose(p.value, spec.stop, rel_tol=1e-9, abs_tol=1e-12)
            branch.end_reason = (f"reached continuation.stop = {spec.stop:g}" if at_stop
                                 else f"came back to continuation.start = {spec.start:g}")
            return True
        kind = ("grazing" if name in GRAZING_DETAIL
                else "period_doubling" if name == "rejoin" else name)
        p.label = kind
        branch.specials.append(Special(kind, DETAILS[name], p, value))
        if name in ENDS:
            what = "grazing" if kind == "grazing" else "rejoined"
            branch.end_reason = (f"{what} at {system.spec.parameter} = {p.value:.10g}: "
                                 f"{DETAILS[name]}")
            return True
    return False


def rejoin_point(system: ShootingSystem, near: Point) -> Point:
    """Where a doubled branch meets the orbit of half its period, from a point ``near`` it
    (halves ~ 0: the locating corrector may land on that orbit, which solves the doubled
    system too, anywhere close): that orbit's period doubling, by the secant method in the
    parameter on its own shooting system (test det(J + I)), written back as the orbit
    traversed twice.  ``near`` itself when the secant does not converge."""
    spec = system.spec
    half = ShootingSystem(dataclasses.replace(spec, period=spec.period // 2), system.m // 2,
                          system.reduce)
    size = (near.z.size - 1) // system.m
    u = near.z[:half.m * size]
    fixed = np.zeros(u.size + 1)
    fixed[-1] = 1.0

    def at(value, u):
        out = correct(half, np.append(u, value), fixed, LOCATE_ITERATIONS)
        if out is None:
            return None, math.nan
        jac = half.orbit(out[0]).jacobian
        return out[0][:-1], float(np.linalg.det(jac + np.eye(jac.shape[0])))

    x0, x1 = near.value, near.value * (1.0 + 1e-7) + 1e-12
    (u0, f0), (u1, f1) = at(x0, u), at(x1, u)
    for _ in range(MAX_BISECTIONS):
        if u0 is None or u1 is None or not (math.isfinite(f1) and f1 != f0):
            return near
        x0, x1, u0, f0 = x1, x1 - f1 * (x1 - x0) / (f1 - f0), u1, f1
        u1, f1 = at(x1, u0)
        if u1 is not None and abs(x1 - x0) <= LOCATE_TOL * (1.0 + abs(x1)):
            break
    else:
        return near
    later = u1.reshape(half.m, size).copy()
    later[:, -1] += half.span(x1)
    z = np.concatenate([u1, later.ravel(), [x1]])
    jac = system.residual(z)[1]
    return make_point(system, z, jac, near.t, near.iterations, near.arclength)


def _lost(spec: ContinuationSpec, name: str, a: Point, b: Point) -> str:
    """Why the branch ends at an event no point of it can locate."""
    other = spec.period // 2 if spec.period % 2 == 0 else spec.period
    return (f"not located: a {name.replace('_', ' ')} test function changes sign between "
            f"{spec.parameter} = {a.value:.10g} and {b.value:.10g} but no point of this branch "
            f"zeroes it (a branch point: another branch, e.g. the period-{other} orbit doubled "
            f"from, crosses here; switch_branch starts the doubled orbit at a located period doubling)")
