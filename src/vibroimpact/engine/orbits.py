"""Periodic orbits by multi-segment shooting with a fixed impact sequence (impulse and
collocation laws, exact method).

An orbit of period p T with m impacts per period is the set of unknowns (x_k, t_k),
k = 0 ... m-1: the state just after impact k and its time.  Segment k flies from (x_k, t_k) to
t_{k+1} (t_m = t_0 + p T) and ends at y_k; the equations are that y_k is on the stop,
g(y_k) = 0, and that the impact map takes it to the next start, M y_k = x_{k+1} (x_m = x_0).
That is m (2n + 1) equations in as many unknowns, solved by Newton with the exact
derivatives (the flight's transition Phi_k and the vector field f):

    d y_k = Phi_k d x_k + f(y_k, t_{k+1}) d t_{k+1} - Phi_k f(x_k, t_k) d t_k.

Newton iterates cannot change the number of impacts per orbit, so unstable orbits are found
as readily as stable ones.  An orbit without impacts (m = 0) is the linear periodic response,
one Newton step on the stroboscopic map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kernels import records as rec
from ..kernels import tangent as tg
from ..scene import Scene
from .model import Model, prepare, prepare_cached
from .runners import run
from .stability import (IMPACT_TIME, STABLE_MARGIN, TOLERANCES, _flight_gap, _min_clearance,
                        multipliers, tangent, tangent_constants, unavailable)

NEWTON_TOL = 1e-11
"""Newton stops when the residual's max norm is below NEWTON_TOL x (1 + the state's size)."""
MAX_NEWTON = 40
TRANSIENT_PERIODS = 300
"""Forcing periods run from the scene's initial state for a guess when none is given."""


@dataclass(frozen=True)
class PeriodicOrbit:
    """A periodic orbit of p forcing periods.

    ``eta``, ``deta``: its state at forcing phase 0 (scene modes); ``impact_times`` in
    (0, p T] and ``impact_velocities`` (v-, at x_i) of its impacts over one orbit, starting
    from that state; ``multipliers`` the eigenvalues of its monodromy over the simulated
    modes (largest modulus first) and ``jacobian`` that monodromy (2n, 2n; rows and columns
    eta then eta' of the simulated modes ``modes``, 0-based); ``stable`` (every |mu| < 1 - STABLE_MARGIN);
    ``min_clearance`` the smallest clearance from the stop at a local maximum of the gap in
    flight (negative: a flight passes through the stop, the orbit is not admissible);
    ``min_impact_velocity``; ``converged``, ``iterations`` and ``residual`` of Newton.
    """

    period: int
    eta: np.ndarray
    deta: np.ndarray
    impact_times: np.ndarray
    impact_velocities: np.ndarray
    multipliers: np.ndarray
    jacobian: np.ndarray
    modes: np.ndarray
    stable: bool
    min_clearance: float
    min_impact_velocity: float
    converged: bool
    iterations: int
    residual: float


def periodic_orbit(scene: Scene, period: int = 1, guess=None, *,
                   transient_periods: int = TRANSIENT_PERIODS) -> PeriodicOrbit:
    """The p-period orbit near ``guess`` = (eta, deta) at forcing phase 0 (scene modes); without
    a guess, the state the scene settles to after ``transient_periods`` periods.  The impact
    sequence is the one the engine finds over p periods from the guess."""
    if not (isinstance(period, (int, np.integer)) and not isinstance(period, bool) and period >= 1):
        raise ValueError(f"period = {period!r}: must be a whole number >= 1 (forcing periods)")
    if not scene.forcing.omega > 0.0:
        raise ValueError(f"forcing.omega = {scene.forcing.omega!r}: must be > 0 for a periodic "
                         "orbit (a forcing period)")
    if scene.obstacle.law == "penalty":
        raise ValueError("obstacle.law = 'penalty': periodic_orbit supports the impulse and "
                         "collocation laws (a contact phase is not an impact)")
    model = prepare_cached(scene)
    why = unavailable(model, scene)
    if why:
        raise ValueError(f"solver.method = {scene.solver.method!r}: {why}")
    T = 2.0 * math.pi / scene.forcing.omega
    if guess is None:
        res = run(model, scene, transient_periods * T, energy_audit=False)
        eta, deta = res.eta, res.deta
    else:
        eta, deta = (np.asarray(v, dtype=np.float64) for v in guess)
        if eta.shape != (model.n_modes,) or deta.shape != (model.n_modes,):
            raise ValueError(f"guess = arrays of shapes {eta.shape}, {deta.shape}: must be "
                             f"(eta, deta) with one value per scene mode ({model.n_modes})")
        dropped = np.ones(model.n_modes, dtype=bool)
        dropped[model.active] = False
        if np.any(dropped & ((eta != 0.0) | (deta != 0.0))):
            model = prepare(scene, reduce=False)     # the guess moves a mode the scene drops
    span = period * T
    act = model.active
    res = run(model, scene, span, eta=eta, deta=deta, energy_audit=False)
    times = res.impacts[:, IMPACT_TIME]
    if times.size == 0:
        x, its, resid = _linear_orbit(model, scene, eta[act], deta[act], span)
        return _orbit(model, scene, period, x, np.zeros(0), its, resid)
    if res.sticks.shape[0]:
        raise ValueError("guess: the run from it sticks to the stop; periodic_orbit shoots "
                         "impact sequences only (no sticking intervals)")
    first = tangent(model, scene, eta[act], deta[act], 0.0, span, res.impacts, res.sticks)
    if first.status != "ok":
        raise ValueError(f"guess: the run from it has no usable impact sequence ({first.reason})")
    starts = first.bases[1:, 1:]          # the state after each impact
    unknowns = np.concatenate([np.append(s, t) for s, t in zip(starts, times)])
    unknowns, its, resid = _newton(model, unknowns, times.size, span)
    return _orbit_from_impacts(model, scene, period, unknowns, times.size, span, its, resid)


def _segment(model: Model, x: np.ndarray, t0: float, t1: float):
    """State y at t1 of the flight from x at t0, and the flight's transition Phi."""
    n = model.omega.shape[0]
    flight, law, system = tangent_constants(model)
    eta, deta = x[:n].copy(), x[n:].copy()
    phi = np.eye(2 * n)
    tg.tangent_run(flight, law, system, TOLERANCES, float(t0), float(t1), eta, deta,
                   np.zeros((0, 2)), phi, np.empty((1, 1 + 2 * n)))
    return np.concatenate([eta, deta]), phi


def _field(model: Model, x: np.ndarray, t: float) -> np.ndarray:
    n = model.omega.shape[0]
    eta, deta = x[:n], x[n:]
    forcing = model.modal_force * math.sin(model.forcing_omega * t) if model.forced else 0.0
    acc = -2.0 * model.decay * deta - model.omega**2 * eta + forcing
    return np.concatenate([deta, acc])


def _impact_matrix(model: Model) -> np.ndarray:
    """M: the impact map's (linear) Jacobian on (eta, eta'): positions kept, eta'+ = G eta'-."""
    n = model.omega.shape[0]
    phi = model.phi_impact
    g = (model.collocation if model.collocation.size
         else np.eye(n) - (1.0 + model.restitution) * np.outer(phi, phi) / model.unit_velocity)
    m = np.eye(2 * n)
    m[n:, n:] = g
    return m


def shooting_residual(model: Model, u: np.ndarray, m: int, span: float, jacobian: bool = True):
    """The shooting residual of ``m`` impacts per orbit of length ``span`` at the unknowns
    ``u`` = (x_0, t_0, ..., x_{m-1}, t_{m-1}), and its exact Jacobian (None unless
    ``jacobian``); m = 0: u is the phase-0 state x and the residual F(x) - x.  What
    continuation corrects."""
    if m == 0:
        y, phi = _segment(model, u, 0.0, span)
        return y - u, (phi - np.eye(u.size)) if jacobian else None
    return _residual(model, u, m, span, jacobian)


def shooting_unknowns(model: Model, scene: Scene, orbit: PeriodicOrbit) -> np.ndarray:
    """The shooting unknowns (x_k, t_k) of a converged orbit (see ``shooting_residual``)."""
    act = model.active
    x0 = np.concatenate([orbit.eta[act], orbit.deta[act]])
    if orbit.impact_times.size == 0:
        return x0
    span = orbit.period * 2.0 * math.pi / scene.forcing.omega
    rows = np.zeros((orbit.impact_times.size, rec.N_IMPACT_FIELDS))
    rows[:, IMPACT_TIME] = orbit.impact_times
    tan = tangent(model, scene, x0[:act.size], x0[act.size:], 0.0, span, rows)
    if tan.status != "ok":
        raise ValueError(f"orbit: its impact sequence cannot be re-propagated ({tan.reason})")
    return np.concatenate([np.append(b[1:], b[0]) for b in tan.bases[1:]])


def orbit_from_unknowns(model: Model, scene: Scene, period: int, u: np.ndarray, m: int,
                        iterations: int = 0, residual: float = 0.0) -> PeriodicOrbit:
    """The ``PeriodicOrbit`` (phase-0 state, impacts, multipliers, clearance) of converged
    shooting unknowns ``u`` with ``m`` impacts per orbit."""
    span = period * 2.0 * math.pi / scene.forcing.omega
    if m == 0:
        return _orbit(model, scene, period, u, np.zeros(0), iterations, residual)
    return _orbit_from_impacts(model, scene, period, u, m, span, iterations, residual)


def impact_velocities(model: Model, u: np.ndarray, m: int, span: float) -> np.ndarray:
    """v- at x_i of each impact of the shooting unknowns ``u`` (empty when m = 0)."""
    n2 = 2 * model.omega.shape[0]
    out = np.empty(m)
    for k in range(m):
        t_next = u[((k + 1) % m) * (n2 + 1) + n2] + (span if k == m - 1 else 0.0)
        y, _ = _segment(model, u[k * (n2 + 1):k * (n2 + 1) + n2], u[k * (n2 + 1) + n2], t_next)
        out[k] = model.phi_impact @ y[n2 // 2:]
    return out


CLEARANCE_SAMPLES = 64
CLEARANCE_ROUNDS = 6
"""``flight_clearance`` samples each flight at CLEARANCE_SAMPLES times and refines each
interior maximum CLEARANCE_ROUNDS times on a grid of as many points over the bracket
around it (the bracket shrinks ~30x a round; the maximum's value is quadratic in it)."""


def flight_clearance(model: Model, u: np.ndarray, m: int, span: float) -> float:
    """The smallest clearance -g at an interior maximum of the gap in the flights of the
    shooting unknowns ``u`` (inf without one; negative: a flight passes through the stop).
    The same quantity as ``PeriodicOrbit.min_clearance``, refined on grids (one compiled call
    each) rather than by golden section: continuation evaluates it at every point."""
    n2 = 2 * model.omega.shape[0]
    if m == 0:
        bases, t_end = np.append(0.0, u)[None, :], span
    else:
        bases = np.array([np.append(u[k * (n2 + 1) + n2], u[k * (n2 + 1):k * (n2 + 1) + n2])
                          for k in range(m)])
        t_end = bases[0, 0] + span
    flight, law, _ = tangent_constants(model)
    ends = np.append(bases[1:, 0], t_end)
    best = -math.inf
    for base, t_b in zip(bases, ends):
        ts = np.linspace(base[0], t_b, CLEARANCE_SAMPLES)
        g = _flight_gap(flight, law.phi, base, ts, n2 // 2)
        for i in np.flatnonzero((g[1:-1] >= g[:-2]) & (g[1:-1] >= g[2:])) + 1:
            lo, hi, top = ts[i - 1], ts[i + 1], g[i]
            for _ in range(CLEARANCE_ROUNDS):
                grid = np.linspace(lo, hi, CLEARANCE_SAMPLES)
                values = _flight_gap(flight, law.phi, base, grid, n2 // 2)
                j = int(np.argmax(values))
                top = max(top, float(values[j]))
                lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
            best = max(best, top)
    return -best if best > -math.inf else math.inf


def _residual(model: Model, u: np.ndarray, m: int, span: float, jacobian: bool):
    """The shooting residual (and its Jacobian): per segment (g(y_k), M y_k - x_{k+1})."""
    n2 = 2 * model.omega.shape[0]
    size = n2 + 1
    imp = _impact_matrix(model)
    normal = np.concatenate([model.phi_impact, np.zeros(n2 // 2)])
    r = np.empty(m * size)
    jac = np.zeros((m * size, m * size)) if jacobian else None
    for k in range(m):
        x, t = u[k * size:k * size + n2], u[k * size + n2]
        nxt = (k + 1) % m
        t_next = u[nxt * size + n2] + (span if nxt == 0 else 0.0)
        y, phi = _segment(model, x, t, t_next)
        rows = slice(k * size, (k + 1) * size)
        r[rows] = np.concatenate([[normal @ y - 1.0], imp @ y - u[nxt * size:nxt * size + n2]])
        if jacobian:
            dy_dx = phi
            dy_dt = -phi @ _field(model, x, t)
            dy_dnext = _field(model, y, t_next)
            block = np.vstack([normal[None, :], imp])     # d r_k / d y_k
            jac[rows, k * size:k * size + n2] += block @ dy_dx
            jac[rows, k * size + n2] += block @ dy_dt
            jac[rows, nxt * size + n2] += block @ dy_dnext
            jac[k * size + 1:(k + 1) * size, nxt * size:nxt * size + n2] -= np.eye(n2)
    return r, jac


def _newton(model: Model, u: np.ndarray, m: int, span: float):
    """Newton with step halving on the residual's max norm; returns (u, iterations, residual)."""
    r, jac = _residual(model, u, m, span, True)
    norm = float(np.max(np.abs(r)))
    for it in range(1, MAX_NEWTON + 1):
        step = np.linalg.solve(jac, -r)
        scale = 1.0
        while True:
            trial = u + scale * step
            r_trial, jac_trial = _residual(model, trial, m, span, True)
            n_trial = float(np.max(np.abs(r_trial)))
            if n_trial < norm or scale < 1e-3:
                break
            scale *= 0.5
        u, r, jac, norm = trial, r_trial, jac_trial, n_trial
        if norm <= NEWTON_TOL * (1.0 + float(np.max(np.abs(u)))):
            return u, it, norm
    return u, MAX_NEWTON, norm


def _linear_orbit(model: Model, scene: Scene, eta, deta, span: float):
    """The impact-free periodic response: x = F(x) with F affine, one Newton step."""
    x = np.concatenate([eta, deta])
    y, phi = _segment(model, x, 0.0, span)
    x = x + np.linalg.solve(np.eye(x.size) - phi, y - x)
    y, _ = _segment(model, x, 0.0, span)
    return x, 1, float(np.max(np.abs(y - x)))


def _orbit_from_impacts(model, scene, period, u, m, span, its, resid):
    """The orbit's state at phase 0 (time p T, i.e. 0) from the converged (x_k, t_k)."""
    n2 = 2 * model.omega.shape[0]
    size = n2 + 1
    T = span / period
    shift = math.floor(u[n2] / T) * T          # t_0 into [0, T): the sequence keeps its phase
    starts = [u[k * size:k * size + n2] for k in range(m)]
    times = np.array([u[k * size + n2] for k in range(m)]) - shift
    k = int(np.searchsorted(times, span, side="right")) - 1    # the segment holding t = p T
    x_zero, _ = _segment(model, starts[k], times[k], span)
    after = np.concatenate([times[k + 1:] - span, times[:k + 1]])   # impacts in (0, p T]
    return _orbit(model, scene, period, x_zero, after, its, resid)


def _orbit(model, scene, period, x_zero, impact_times, its, resid) -> PeriodicOrbit:
    n = model.omega.shape[0]
    span = period * 2.0 * math.pi / scene.forcing.omega
    rows = np.zeros((impact_times.size, rec.N_IMPACT_FIELDS))
    rows[:, IMPACT_TIME] = impact_times
    tan = tangent(model, scene, x_zero[:n], x_zero[n:], 0.0, span, rows)
    mu = multipliers(tan.jacobian)
    velocities = np.array([model.phi_impact @ _segment(model, b[1:], b[0], t)[0][n:]
                           for b, t in zip(tan.bases[:-1], impact_times)])
    eta = np.zeros(model.n_modes)
    deta = np.zeros(model.n_modes)
    eta[model.active], deta[model.active] = x_zero[:n], x_zero[n:]
    converged = bool(resid <= NEWTON_TOL * (1.0 + float(np.max(np.abs(x_zero)))) * 10
                     and tan.status == "ok")
    return PeriodicOrbit(
        period=int(period), eta=eta, deta=deta, impact_times=impact_times,
        impact_velocities=velocities, multipliers=mu, jacobian=tan.jacobian,
        modes=model.active.copy(),
        stable=bool(np.all(np.abs(mu) < 1.0 - STABLE_MARGIN)),
        min_clearance=_min_clearance(model, tan.bases, span) if tan.bases.size else math.nan,
        min_impact_velocity=float(np.min(velocities, initial=math.inf)),
        converged=converged, iterations=int(its), residual=float(resid))
