"""Stability of the exact method's trajectories: the exact Jacobian of the stroboscopic map
(a post-pass over a run's recorded impacts, kernels/tangent.py), Floquet multipliers, the
closed-form multipliers of the modes left out of the simulation, and Lyapunov exponents.

Where the Jacobian is not defined or not available the result is NaN with a reason, never a
wrong number: only the ``exact`` method; the impulse and collocation laws and the linear
penalty law (exponent 1, no contact damping); no impact at (near) zero velocity; no penalty
contact and no sticking interval across a section (start or end) time; each sticking
interval begun at an impact (the held phase starts at the impact's time, from the state put
on the stop; kernels/tangent.py has the complete-chattering limit map this gives), its
recorded start that impact's accumulation point, its release at zero force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..kernels import records as rec
from ..kernels import status as st
from ..kernels import tangent as tg
from ..kernels.decisions import accumulation_point
from ..kernels.flight import flight_model
from ..kernels.stick import stick_model
from ..scene import Scene, Solver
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
RELEASE_TOL = 1e-8
"""Largest |lam| / (|l0| + |beta| + 1) accepted at a recorded release when the held phase is
re-propagated (the engine's release is at lam ~ 1e-13)."""
STICK_START_TOL = 1e-12
"""A sticking row's start must be its impact's accumulation point to this (times |t| + 1)."""


def tangent_tolerances(solver: Solver) -> tg.TangentTolerances:
    """The tangent pass's tolerances, with the solver's decision thresholds to replay."""
    return _tolerances(float(solver.chatter_velocity_tol), float(solver.penetration_tol))


@lru_cache(maxsize=32)
def _tolerances(chatter_velocity: float, penetration: float) -> tg.TangentTolerances:
    return tg.TangentTolerances(gap=GAP_TOL, velocity=VELOCITY_TOL, force=RELEASE_TOL,
                                chatter_velocity=chatter_velocity, penetration=penetration)


TOLERANCES = tangent_tolerances(Solver())
"""At the default solver tolerances (flights without events need no others)."""
STABLE_MARGIN = 1e-9
"""``stable``: every coupled multiplier has |mu| < 1 - STABLE_MARGIN."""

IMPACT_TIME = rec.IMPACT_COLUMNS["impact_time"]
DURATION = rec.IMPACT_COLUMNS["contact_duration"]
VELOCITY_BEFORE = rec.IMPACT_COLUMNS["velocity_before"]
STICK_START = rec.STICK_COLUMNS["stick_start"]
STICK_END = rec.STICK_COLUMNS["stick_end"]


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
    contact across a section time, or a sticking interval the tangent pass cannot take
    (``held_durations``)."""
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
    return held_durations(model, impacts, sticks, section_times)[1]


def held_durations(model: Model, impacts: np.ndarray, sticks, section_times):
    """(durations, reason): for each impact row the held phase it begins (0 where none), and
    why the sticking rows between the first and last section time cannot be taken ("" when
    they can; durations then None).

    The engine holds the beam from the impact at which it decides (kernels/tangent.py), so
    each sticking row must follow an impact after the previous release, with no impact in
    between, its recorded start that impact's accumulation point (else the held phase began
    later, in flight, at a time no row records), and lie between two section times: an
    interval open at one, or still open at the end of the run, has no map of its own.
    """
    durations = np.zeros(impacts.shape[0])
    sticks = np.zeros((0, rec.N_STICK_FIELDS)) if sticks is None else np.asarray(sticks)
    if model.penalty or sticks.shape[0] == 0:
        return durations, ""
    times = impacts[:, IMPACT_TIME]
    first, last = float(section_times[0]), float(section_times[-1])
    released = -math.inf
    for start, end in sticks[:, [STICK_START, STICK_END]]:
        k = int(np.searchsorted(times, start, side="right")) - 1
        held = times[k] if k >= 0 else -math.inf
        if end > first and held < last:
            why = _held_phase_refusal(times, k, released, start, end, section_times,
                                      model.restitution)
            if why:
                return None, why
            durations[k] = end - held
        released = end
    return durations, ""


def _held_phase_refusal(times, k, released, start, end, section_times, restitution) -> str:
    """Why the sticking row (start, end) after impact k cannot be taken ("" if it can)."""
    if k < 0 or not times[k] > released:
        return ("a sticking interval begins without an impact (the run starts on the stop, "
                "or the beam was back on it within one step of a release)")
    held = times[k]
    if np.any((section_times >= held) & (section_times <= end)):
        return (f"a sticking interval (held from t = {held:.9g} to {end:.9g}) is open at a "
                "section time (or at the end of the run)")
    if k + 1 < times.size and times[k + 1] < end:
        return f"an impact is recorded at t = {times[k + 1]:.9g} while the beam is held"
    before = times[k - 1] if k >= 1 else -math.inf
    expected = accumulation_point(held, held, before, restitution)
    if not abs(start - expected) <= STICK_START_TOL * (abs(start) + 1.0):
        return (f"the sticking interval from t = {start:.9g} did not begin at the impact at "
                f"t = {held:.9g} (its start is not that impact's accumulation point): the held "
                "phase began later, in flight, or the impacts before it were not recorded")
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
    sections = np.array([t0, t1], dtype=np.float64)
    why = screen(model, scene, impacts, sticks, sections)
    if why:
        return _nan_tangent(n, k, "unavailable", why)
    events = stop_events(model, impacts, sticks, sections)
    events = np.ascontiguousarray(events[(events[:, 0] > t0) & (events[:, 0] <= t1)])
    flight, law, system = tangent_constants(model)
    e = np.array(eta, dtype=np.float64)
    d = np.array(deta, dtype=np.float64)
    bases = np.empty((events.shape[0] + 1, 1 + 2 * n))
    code = tg.tangent_run(flight, law, system, tangent_tolerances(scene.solver), float(t0),
                          float(t1), e, d, events, cols, bases)
    if code != tg.OK:
        return _nan_tangent(n, k, tg.NAMES[code], tg.MESSAGES[code])
    return Tangent(cols, "ok", "", e, d, bases)


def stop_events(model: Model, impacts: np.ndarray, sticks, section_times) -> np.ndarray:
    """The tangent pass's event rows (m, 2), C-ordered: each impact's time and the time then
    spent on the stop (penalty: the contact's duration; else the held phase it begins).
    Call after ``screen`` has accepted the rows."""
    events = np.ascontiguousarray(impacts[:, [IMPACT_TIME, DURATION]])
    if not model.penalty:
        events[:, 1] = held_durations(model, impacts, sticks, section_times)[0]
    return events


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
    sections = t_first + period * np.arange(k + 1)
    why = screen(model, scene, impacts, sticks, sections)
    if why or k < 1:
        return math.nan, "unavailable", why or "no complete forcing period"
    events = stop_events(model, impacts, sticks, sections)
    flight, law, system = tangent_constants(model)
    vector = np.full((2 * n, 1), 1.0 / math.sqrt(2 * n))
    logs = np.zeros(k)
    code = tg.tangent_periods(flight, law, system, tangent_tolerances(scene.solver),
                              float(t_first), float(period),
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
