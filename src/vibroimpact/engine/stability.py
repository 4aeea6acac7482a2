"""Stability of the exact method's trajectories: the exact Jacobian of the stroboscopic map
(a post-pass over a run's recorded impacts, kernels/tangent.py), Floquet multipliers, the
closed-form multipliers of the modes left out of the simulation, and Lyapunov exponents.

Where the Jacobian is not defined or not available the result is NaN with a reason, never a
wrong number: only the ``exact`` method; the impulse and collocation laws and the linear
penalty law (exponent 1, no contact damping); no sticking interval in the stretch; no impact
at (near) zero velocity; no penalty contact across the start or end time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kernels import records as rec
from ..kernels import status as st
from ..kernels import tangent as tg
from ..kernels.flight import flight_model
from ..kernels.stick import stick_model
from ..scene import Scene
from .closed_form import modal_tables
from .memo import IdentityCache
from .model import Model, prepare, prepare_cached
from .runners import run

GAP_TOL = 1e-8
"""Largest |g| accepted at a recorded event time when the stretch is re-propagated (the
engine's events meet the stop to ~1e-14; more means the events are not this trajectory's)."""
VELOCITY_TOL = 1e-6
"""Smallest impact velocity v- whose saltation (1/v- terms) is used; slower impacts give NaN
(grazing: the map's Jacobian is singular there)."""
TOLERANCES = tg.TangentTolerances(gap=GAP_TOL, velocity=VELOCITY_TOL)
STABLE_MARGIN = 1e-9
"""``stable``: every coupled multiplier has |mu| < 1 - STABLE_MARGIN."""

IMPACT_TIME = rec.IMPACT_COLUMNS["impact_time"]
DURATION = rec.IMPACT_COLUMNS["contact_duration"]
VELOCITY_BEFORE = rec.IMPACT_COLUMNS["velocity_before"]


@dataclass(frozen=True)
class Tangent:
    """The flow's Jacobian over a stretch of a run, over the simulated modes.

    ``jacobian`` (2n, k): D(flow) applied to the k given columns (the identity: the full
    Jacobian), rows and columns (eta, eta') of the simulated modes ``model.active``; NaN when
    ``status`` is not "ok", and ``reason`` then says why.  ``eta``, ``deta``: the state at the
    end, re-propagated; ``bases`` (m + 1, 1 + 2n): time and state at each flight's start.
    """

    jacobian: np.ndarray
    status: str
    reason: str
    eta: np.ndarray
    deta: np.ndarray
    bases: np.ndarray


def unavailable(model: Model, scene: Scene) -> str:
    """Why this scene's Jacobian cannot be computed ("" when it can)."""
    if scene.solver.method != "exact":
        return (f"solver.method is {scene.solver.method!r}: the Jacobian is built for the "
                "exact method only")
    if model.penalty and (model.exponent != 1.0 or model.contact_damping != 0.0):
        return ("a nonlinear penalty law (exponent != 1 or contact_damping != 0) has no "
                "closed-form contact phase")
    return ""


def screen(model: Model, scene: Scene, impacts: np.ndarray, sticks, section_times) -> str:
    """Why the Jacobian between consecutive ``section_times`` of a run with these impact and
    sticking rows is not available ("" when it is): the scene (``unavailable``), a penalty
    contact across a section time, or sticking between the first and last."""
    why = unavailable(model, scene)
    if why:
        return why
    if model.penalty and impacts.shape[0]:
        starts = impacts[:, IMPACT_TIME]
        ends = starts + impacts[:, DURATION]
        inside = np.searchsorted(section_times, ends, side="left") - np.searchsorted(
            section_times, starts, side="left")
        if np.any(inside > 0):      # a section time t with start <= t < end
            return "a penalty contact spans a section time (forcing phase 0)"
    if sticks is not None and len(sticks) and np.any(
            (np.asarray(sticks)[:, 1] > section_times[0])
            & (np.asarray(sticks)[:, 0] < section_times[-1])):
        return ("the beam sticks to the stop in the stretch (the complete-chattering limit "
                "map is not implemented)")
    return ""


def _build_constants(model: Model):
    modes, packed = modal_tables(model)
    law = tg.TangentLaw(code=int(model.law_code), phi=model.phi_impact,
                        unit_velocity=float(model.unit_velocity),
                        restitution=float(model.restitution), collocation=model.collocation)
    system = stick_model(packed, float(model.forcing_omega), bool(model.forced))
    return flight_model(modes), law, system


_CONSTANTS = IdentityCache(8)


def tangent_constants(model: Model):
    """(Flight, TangentLaw, StopSystem) of a Model, built once per Model."""
    return _CONSTANTS.get((model,), lambda: _build_constants(model))


def _nan_tangent(n: int, columns: int, status: str, reason: str) -> Tangent:
    nan = np.full(n, np.nan)
    return Tangent(np.full((2 * n, columns), np.nan), status, reason, nan, nan.copy(),
                   np.zeros((0, 1 + 2 * n)))


def tangent(model: Model, scene: Scene, eta, deta, t0: float, t1: float, impacts,
            sticks=None, columns=None) -> Tangent:
    """The Jacobian of the flow from t0 to t1 along the run that starts at (eta, deta)
    (simulated modes) at t0 and has the impact rows ``impacts`` (records.IMPACT_FIELDS; rows
    outside (t0, t1] are ignored) and sticking rows ``sticks``.  ``columns`` (2n, k): the
    tangent vectors to carry (default the identity)."""
    n = model.omega.shape[0]
    cols = np.eye(2 * n) if columns is None else np.array(columns, dtype=np.float64, order="C")
    k = cols.shape[1]
    impacts = np.asarray(impacts, dtype=np.float64).reshape(-1, rec.N_IMPACT_FIELDS)
    why = screen(model, scene, impacts, sticks, np.array([t0, t1]))
    if why:
        return _nan_tangent(n, k, "unavailable", why)
    times = impacts[:, IMPACT_TIME]
    inside = (times > t0) & (times <= t1)
    # C order always (column indexing can give F order): one compiled specialisation
    events = np.ascontiguousarray(impacts[inside][:, [IMPACT_TIME, DURATION]])
    flight, law, system = tangent_constants(model)
    e = np.array(eta, dtype=np.float64)
    d = np.array(deta, dtype=np.float64)
    bases = np.empty((events.shape[0] + 1, 1 + 2 * n))
    code = tg.tangent_run(flight, law, system, TOLERANCES, float(t0), float(t1), e, d, events, cols,
                          bases)
    if code != tg.OK:
        return _nan_tangent(n, k, tg.NAMES[code], tg.MESSAGES[code])
    return Tangent(cols, "ok", "", e, d, bases)


def multipliers(jacobian: np.ndarray) -> np.ndarray:
    """The eigenvalues of a monodromy matrix, largest modulus first (NaN if it has NaN)."""
    if not np.all(np.isfinite(jacobian)):
        return np.full(jacobian.shape[0], np.nan + 0j)
    mu = np.linalg.eigvals(jacobian)
    return mu[np.lexsort((-mu.imag, -np.abs(mu)))]


def uncoupled_multipliers(scene: Scene, model: Model, periods: int) -> np.ndarray:
    """The closed-form multipliers e^{(-zeta omega +- i omega_d) p T} of the modes left out of
    the simulation (they fly freely, never feeling the stop): one pair per dropped mode, in
    mode order (+ frequency first).  Empty when every mode is simulated."""
    dropped = np.array(model.dropped, dtype=np.int64)
    if dropped.size == 0 or scene.forcing.omega <= 0.0:
        return np.zeros(0, dtype=complex)
    omega = (dropped * np.pi) ** 2
    zeta = scene.beam.damping
    span = periods * 2.0 * np.pi / scene.forcing.omega
    lam = -zeta * omega + 1j * omega * math.sqrt(1.0 - zeta * zeta)
    return np.stack([np.exp(lam * span), np.exp(np.conj(lam) * span)], axis=1).ravel()


def lyapunov_from_periods(model: Model, scene: Scene, states: np.ndarray, period: float,
                          t_first: float, impacts: np.ndarray, sticks=None):
    """Finite-time largest Lyapunov exponent (per unit time) over consecutive forcing periods.

    ``states`` (k + 1, 2n): the run's stroboscopic states at t_first + i T (simulated modes);
    each period is re-propagated from the run's own state at its start (no re-propagation
    error accumulates) carrying one tangent vector, renormalised every period (the QR method
    with one column).  Returns (exponent, status, reason); NaN where a period's Jacobian is
    not available.
    """
    n = model.omega.shape[0]
    k = states.shape[0] - 1
    impacts = np.asarray(impacts, dtype=np.float64).reshape(-1, rec.N_IMPACT_FIELDS)
    why = screen(model, scene, impacts, sticks, t_first + period * np.arange(k + 1))
    if why or k < 1:
        return math.nan, "unavailable", why or "no complete forcing period"
    events = np.ascontiguousarray(impacts[:, [IMPACT_TIME, DURATION]])
    flight, law, system = tangent_constants(model)
    vector = np.full((2 * n, 1), 1.0 / math.sqrt(2 * n))
    logs = np.zeros(k)
    code = tg.tangent_periods(flight, law, system, TOLERANCES, float(t_first), float(period),
                              np.ascontiguousarray(states, dtype=np.float64), events, vector, logs)
    if code != tg.OK:
        return math.nan, tg.NAMES[code], tg.MESSAGES[code]
    return float(np.sum(logs)) / (k * period), "ok", ""


def compile_kernels(model: Model, scene: Scene) -> None:
    """Compile (or load from numba's cache) the tangent kernels by running both over a tiny
    stretch without impacts: sweeps do this in the parent before their workers start, so a
    cold start compiles them once, with one notice, instead of once in every worker."""
    if unavailable(model, scene):
        return
    n = model.omega.shape[0]
    span = 1e-3 * (2.0 * math.pi / scene.forcing.omega if scene.forcing.omega > 0 else 1.0)
    none = np.zeros((0, rec.N_IMPACT_FIELDS))
    tangent(model, scene, np.zeros(n), np.zeros(n), 0.0, span, none)
    lyapunov_from_periods(model, scene, np.zeros((2, 2 * n)), span, 0.0, none)


@dataclass(frozen=True)
class StroboscopicMap:
    """The p-period stroboscopic map at one state (forcing phase 0) and what continuation needs.

    ``eta``, ``deta``: the image over the scene's modes (the engine's own run);
    ``jacobian`` (2n, 2n) over the simulated modes ``modes`` (0-based scene mode indices;
    rows and columns eta then eta'), NaN unless ``status`` is "ok" (``reason`` says why);
    ``multipliers`` its eigenvalues, largest modulus first; ``impact_times`` and
    ``impact_velocities`` (v-) of the impacts (penalty: contacts) in (0, pT];
    ``min_clearance``: the smallest clearance -g at a local maximum of the gap in flight
    (away from impacts; inf if no flight has an interior maximum); ``min_impact_velocity``
    (inf without impacts); ``run_status`` the run's status name.
    """

    eta: np.ndarray
    deta: np.ndarray
    jacobian: np.ndarray
    modes: np.ndarray
    multipliers: np.ndarray
    status: str
    reason: str
    impact_times: np.ndarray
    impact_velocities: np.ndarray
    min_clearance: float
    min_impact_velocity: float
    run_status: str


def stroboscopic_map(scene: Scene, eta=None, deta=None, periods: int = 1,
                     model: Model | None = None) -> StroboscopicMap:
    """Run the scene ``periods`` forcing periods from (eta, deta) (scene modes; default its
    initial state) at t = 0 (forcing phase 0) and return the image, the map's exact Jacobian
    and the impact sequence (see ``StroboscopicMap``).  ``model``: the scene's prepared Model
    to reuse (default ``prepare_cached``; every mode is kept when the state moves a mode the
    scene would drop)."""
    if not (isinstance(periods, (int, np.integer)) and not isinstance(periods, bool)
            and periods >= 1):
        raise ValueError(f"periods = {periods!r}: must be a whole number >= 1")
    if not scene.forcing.omega > 0.0:
        raise ValueError(f"forcing.omega = {scene.forcing.omega!r}: must be > 0 for a "
                         "stroboscopic map (a forcing period)")
    model = prepare_cached(scene) if model is None else model
    e0, d0 = (model.eta0 if eta is None else np.asarray(eta, dtype=np.float64),
              model.deta0 if deta is None else np.asarray(deta, dtype=np.float64))
    for name, value in (("eta", e0), ("deta", d0)):
        if value.shape != (model.n_modes,):
            raise ValueError(f"{name} = array of shape {value.shape}: must have one value per "
                             f"scene mode ({model.n_modes})")
    dropped = np.ones(model.n_modes, dtype=bool)
    dropped[model.active] = False
    if np.any(dropped & ((e0 != 0.0) | (d0 != 0.0))):
        model = prepare(scene, reduce=False)
    span = int(periods) * 2.0 * math.pi / scene.forcing.omega
    res = run(model, scene, span, eta=e0, deta=d0, energy_audit=False)
    act = model.active
    records = res.impacts
    if res.status != st.OK:
        tan = _nan_tangent(act.size, 2 * act.size, "unavailable",
                           f"the run did not reach the end: {st.MESSAGES[res.status]}")
    else:
        tan = tangent(model, scene, e0[act], d0[act], 0.0, span, records, res.sticks)
    return StroboscopicMap(
        eta=res.eta, deta=res.deta, jacobian=tan.jacobian, modes=act.copy(),
        multipliers=multipliers(tan.jacobian), status=tan.status, reason=tan.reason,
        impact_times=records[:, IMPACT_TIME].copy(),
        impact_velocities=records[:, VELOCITY_BEFORE].copy(),
        min_clearance=_min_clearance(model, tan.bases, span),
        min_impact_velocity=float(np.min(records[:, VELOCITY_BEFORE], initial=math.inf)),
        run_status=st.NAMES[res.status])


def _min_clearance(model: Model, bases: np.ndarray, t_end: float,
                   samples: int = 64) -> float:
    """The smallest clearance -g over the interior local maxima of the gap in each flight
    (from the flight bases), each refined by golden section; inf without such a maximum."""
    if bases.shape[0] == 0:
        return math.inf
    flight, law, _ = tangent_constants(model)
    n = model.omega.shape[0]
    ends = np.append(bases[1:, 0], t_end)
    best = -math.inf
    for base, t_b in zip(bases, ends):
        def gap(t, base=base):
            return float(_flight_gap(flight, law.phi, base, np.atleast_1d(t), n)[0])
        ts = np.linspace(base[0], t_b, samples)
        g = _flight_gap(flight, law.phi, base, ts, n)
        for i in np.flatnonzero((g[1:-1] >= g[:-2]) & (g[1:-1] >= g[2:])) + 1:
            best = max(best, _golden_max(gap, ts[i - 1], ts[i + 1]))
    return -best if best > -math.inf else math.inf


def _flight_gap(flight, phi, base, times, n):
    """g(t) at ``times`` in the flight starting at ``base`` (t, eta, deta)."""
    out = np.empty(times.shape[0])
    tg.flight_gaps(flight, phi, float(base[0]), np.ascontiguousarray(base[1:n + 1]),
                   np.ascontiguousarray(base[n + 1:]), np.ascontiguousarray(times, dtype=np.float64), out)
    return out


def _golden_max(f, lo, hi, iterations=60):
    """max of a unimodal f on [lo, hi] by golden section."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = f(d)
    return max(fc, fd)
