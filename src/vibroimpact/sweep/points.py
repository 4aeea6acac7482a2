"""Bifurcation points: one run per point reduced to stroboscopic samples, impacts per forcing
period and the orbit it settled on; a chunk of points (chained for continuation) per call."""

from __future__ import annotations

import math
import time

import numpy as np

from ..engine import PointModels, compile_kernels, prepare
from ..engine import run as run_model
from ..engine import stability as stab
from ..kernels import status as st
from ..kernels.records import IMPACT_COLUMNS
from ..scene import Scene
from .bifurcation import BifurcationSpec, point_modes, point_scene
from .spec import ERROR, NOT_RUN

IMPACT_TIME = IMPACT_COLUMNS["impact_time"]
VELOCITY_BEFORE = IMPACT_COLUMNS["velocity_before"]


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


def simulate_point(scene: Scene, transient_periods: int, record_periods: int, max_period: int,
                   tolerance: float, state=None, stability: bool = False, model=None) -> dict:
    """Simulate one sweep point and reduce it to stroboscopic samples and per-period data.

    ``state`` = (eta, deta) over the scene's modes starts the run there (continuation),
    else the scene's initial state; ``stability`` adds the Floquet multipliers and the
    largest Lyapunov exponent (``point_stability``).  Returns the per-point arrays of a sweep (without
    ``pid``, ``message`` and ``wall_time``); ``carry`` is the state for the next point.
    ``model``: the scene's Model when the caller has it (else built here).
    """
    model = prepare(scene) if model is None else model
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
    # a period counts only if the run got through it
    complete = rec if status == st.OK else max(0, min(rec, int(math.floor(res.t_reached / period + 1e-9)) - tr))
    impacts, vmax = _impacts_per_period(res.impacts, period, tr, rec, complete)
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
    out = dict(
        status=int(status), strobe=strobe, impacts=impacts, max_impact_velocity=vmax,
        orbit_period=int(p), orbit_impacts=orbit_impacts,
        periods_reached=res.t_reached / period, impacts_total=int(res.impacts_total),
        eta_last=eta_last, eta_dot_last=deta_last, eta_final=res.eta.copy(),
        eta_dot_final=res.deta.copy(), carry=carry,
    )
    if stability:
        out.update(point_stability(model, scene, res, int(p), tr, rec, status))
    return out


STABLE_FLAGS = {-1: "unknown", 0: "unstable", 1: "stable"}
LYAPUNOV_METHODS = {0: "none", 1: "monodromy", 2: "finite_time"}
"""``lyapunov_method``: none (NaN), ln|mu_max| / (p T) from the monodromy of a periodic point,
or the finite-time estimate over the recorded periods (tangent propagation, renormalised
every period)."""


def point_stability(model, scene: Scene, res, p: int, tr: int, rec: int, status: int) -> dict:
    """Floquet multipliers of the detected p-period orbit (the monodromy over the last p
    recorded periods, coupled modes) padded to 2 x scene modes, the dropped modes' closed-form
    multipliers, ``stable`` and the largest Lyapunov exponent per unit time."""
    n = scene.beam.modes
    period = 2.0 * math.pi / scene.forcing.omega
    na = model.active.size
    k = res.samples.shape[0]
    mu = np.full(2 * n, np.nan + 0j)
    stable, lyap, method, reason = -1, math.nan, 0, ""
    if status == st.OK and p > 0:
        start = res.samples[rec - p]
        tan = stab.tangent(model, scene, start[:na], start[na:], (tr + rec - p) * period,
                           (tr + rec) * period, res.impacts, res.sticks)
        reason = tan.reason
        if tan.status == "ok":
            mu[:2 * na] = stab.multipliers(tan.jacobian)
            top = float(np.abs(mu[0]))
            stable = int(top < 1.0 - stab.STABLE_MARGIN)
            lyap, method = math.log(top) / (p * period), 1
    elif k >= 2:
        states = res.samples if status != st.OK else np.vstack(
            [res.samples, np.concatenate([res.eta[model.active], res.deta[model.active]])])
        lyap, _, reason = stab.lyapunov_from_periods(model, scene, states, period, tr * period,
                                                     res.impacts, res.sticks)
        method = 2 if math.isfinite(lyap) else 0
    free = np.full(2 * n, np.nan + 0j)
    if p > 0:
        dropped = stab.uncoupled_multipliers(scene, model, p)
        free[:dropped.size] = dropped
    return dict(multiplier_abs=np.abs(mu), multiplier_arg=np.angle(mu),
                max_multiplier=float(np.abs(mu[0])), stable=stable,
                uncoupled_multiplier_abs=np.abs(free), uncoupled_multiplier_arg=np.angle(free),
                lyapunov_max=lyap, lyapunov_method=method, stability_message=reason)


def _impacts_per_period(records: np.ndarray, period: float, tr: int, rec: int, complete: int):
    """Impact count and largest pre-impact velocity in each of the first ``complete``
    recorded forcing periods (NaN beyond them, and NaN velocity in a period without impact)."""
    impacts = np.full(rec, np.nan)
    vmax = np.full(rec, np.nan)
    if complete:
        t_imp = records[:, IMPACT_TIME]
        idx = np.floor(t_imp / period).astype(np.int64) - tr
        idx = np.clip(idx, 0, rec - 1)
        keep = idx < complete
        idx, v = idx[keep], records[keep, VELOCITY_BEFORE]
        counts = np.bincount(idx, minlength=rec)[:complete]
        impacts[:complete] = counts
        best = np.full(rec, -np.inf)
        np.maximum.at(best, idx, v)
        best = best[:complete]
        vmax[:complete] = np.where(counts > 0, best, np.nan)
    return impacts, vmax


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


def _failed_point(n_modes: int, rec: int, status: int, state, stability: bool) -> dict:
    nan_m = np.full(n_modes, np.nan)
    extra = {}
    if stability:
        nan_2m = np.full(2 * n_modes, np.nan)
        extra = dict(multiplier_abs=nan_2m, multiplier_arg=nan_2m, max_multiplier=math.nan,
                     stable=-1, uncoupled_multiplier_abs=nan_2m, uncoupled_multiplier_arg=nan_2m,
                     lyapunov_max=math.nan, lyapunov_method=0, stability_message="")
    return extra | dict(status=int(status), strobe=np.full((rec, 2), np.nan), impacts=np.full(rec, np.nan),
                max_impact_velocity=np.full(rec, np.nan), orbit_period=0, orbit_impacts=-1,
                periods_reached=0.0, impacts_total=0, eta_last=nan_m, eta_dot_last=nan_m,
                eta_final=nan_m, eta_dot_final=nan_m, carry=state)


def unfinished_points(spec: BifurcationSpec, n_modes: int, count: int) -> dict:
    """The arrays of ``count`` points not run yet (status ``not_run``), as ``compute_points``
    returns them: what a streamed file holds for a point until it is written."""
    row = _failed_point(n_modes, spec.record_periods, NOT_RUN, None, spec.stability)
    row.pop("carry")
    row.update(wall_time=math.nan, pid=-1, message="", carry_valid=False,
               carry_eta=np.zeros(n_modes), carry_deta=np.zeros(n_modes))
    for key in MULTIPLIER_KEYS:
        if key in row:
            row[key] = _pad(row[key], 2 * n_modes)
    return _stack([row] * count)


def _pad(vector, n, fill=np.nan):
    out = np.full(n, fill)
    v = np.asarray(vector, dtype=np.float64)[:n]
    out[: v.shape[0]] = v
    return out


def compute_points(spec: BifurcationSpec, n_modes: int, pieces) -> dict:
    """Run the pieces of one chunk: ((point ids, chained?, start state), ...) -> stacked
    per-point arrays, modal vectors padded to ``n_modes``.  A point that raises gets status
    ``error`` and the chunk goes on."""
    rec = spec.record_periods
    nm = n_modes
    rows = []
    models = PointModels()
    for ids, chained, start in pieces:
        state = start
        for pid in ids:
            t0 = time.perf_counter()
            message = ""
            given = state if chained else None
            try:
                scene = point_scene(spec, pid)
                out = simulate_point(scene, spec.transient_periods, rec, spec.max_period,
                                     spec.tolerance, state=given, stability=spec.stability,
                                     model=models.get(scene))
            except Exception as exc:  # one bad point never stops the sweep
                out = _failed_point(point_modes(spec, pid), rec, ERROR, given, spec.stability)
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
            for key in MULTIPLIER_KEYS:
                if key in out:
                    out[key] = _pad(out[key], 2 * nm)
            rows.append(out)
    return _stack(rows)


MULTIPLIER_KEYS = ("multiplier_abs", "multiplier_arg", "uncoupled_multiplier_abs",
                   "uncoupled_multiplier_arg")


def _stack(rows: list[dict]) -> dict:
    result = {}
    for key in rows[0]:
        values = [r[key] for r in rows]
        result[key] = np.array(values, dtype=str) if key in ("message", "stability_message") else np.array(values)
    return result


def warm_kernels(spec: BifurcationSpec) -> None:
    """Compile (or load) the kernels once in the parent before workers start (the first
    point's scene stands for all: a sweep changes values, not the method), the tangent
    kernels too when the sweep computes stability."""
    scene = point_scene(spec, 0)
    compile_kernels(scene)
    if spec.stability:
        stab.compile_kernels(prepare(scene), scene)
