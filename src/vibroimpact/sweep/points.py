"""Bifurcation points: one run per point reduced to stroboscopic samples, impacts per forcing
period and the orbit it settled on; a chunk of points (chained for continuation) per call."""

from __future__ import annotations

import contextlib
import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from ..compiling import compile_alongside
from ..engine import PointModels, compile_kernels, prepare
from ..engine import run as run_model
from ..engine import stability as stab
from ..engine.closed_form import BatchRunner
from ..engine.direct import DirectCalls
from ..kernels import status as st
from ..kernels.records import N_IMPACT_FIELDS
from ..kernels.strobe import PointModes, PointRows, RunView, Sampling, orbit_period, reduce_run
from ..scene import EXACT_METHODS, Scene
from .bifurcation import BifurcationSpec, point_scene, point_scenes
from .spec import ERROR, NOT_RUN


def strobe_times(omega: float, transient_periods: int, record_periods: int) -> np.ndarray:
    """t = k 2 pi/omega for k = transient ... transient + record - 1 (forcing phase zero)."""
    return _period_numbers(transient_periods, record_periods) * (2.0 * math.pi / omega)


def classify_orbit(states: np.ndarray, omega: np.ndarray, max_period: int,
                   tolerance: float) -> int:
    """Smallest p <= min(max_period, len(states) // 2) with states[k + p] ~ states[k] for all k.

    ``states`` is (k, 2n): modal displacements then velocities at consecutive stroboscopic
    samples; ``omega`` the n natural frequencies.  Distances are in the energy norm
    ||(omega eta, eta')|| (sqrt(2E)), relative to the largest norm in the window:
    p qualifies if max_k ||x_{k+p} - x_k|| <= tolerance * max_k ||x_k||.  The orbit must be seen
    at least twice in the window.  Returns 0 if no p qualifies or a sample is not finite.
    (Compiled: ``kernels.strobe.orbit_period``.)
    """
    states = np.ascontiguousarray(states, dtype=np.float64)
    omega = np.ascontiguousarray(omega, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != 2 * omega.shape[0]:
        raise ValueError(f"states: shape {states.shape}, expected (k, {2 * omega.shape[0]})")
    return int(orbit_period(states, omega, int(max_period), float(tolerance)))


def simulate_point(scene: Scene, transient_periods: int, record_periods: int, max_period: int,
                   tolerance: float, state=None, stability: bool = False) -> dict:
    """Simulate one sweep point and reduce it to stroboscopic samples and per-period data.

    ``state`` = (eta, deta) over the scene's modes starts the run there (continuation),
    else the scene's initial state; ``stability`` adds the Floquet multipliers and the
    largest Lyapunov exponent (``point_stability``).  Returns the per-point arrays of a sweep
    (without ``pid``, ``message`` and ``wall_time``); ``carry`` is the state for the next point.
    """
    settings = _Settings(transient_periods, record_periods, max_period, tolerance, stability)
    n = scene.beam.modes
    rows = _blank_rows(settings, n, 1)
    carry = _reduce_point(rows, 0, scene, prepare(scene), settings, state, None)
    out = {key: values[0] for key, values in rows.items() if key not in _CHUNK_KEYS}
    for key in ("status", "orbit_period", "orbit_impacts", "impacts_total"):
        out[key] = int(out[key])
    if stability:
        out["stable"], out["lyapunov_method"] = int(out["stable"]), int(out["lyapunov_method"])
        out["stability_message"] = str(out["stability_message"])
    out["carry"] = carry
    return out


_CHUNK_KEYS = ("pid", "message", "wall_time", "carry_valid", "carry_eta", "carry_deta")
"""What a chunk adds to a point's own arrays."""


@dataclass(frozen=True)
class _Settings:
    """A bifurcation sweep's sampling settings, as a point needs them."""

    transient_periods: int
    record_periods: int
    max_period: int
    tolerance: float
    stability: bool


def _reduce_point(rows: dict, r: int, scene: Scene, model, settings: _Settings, state,
                  runners: dict | None, reduced: PointRows | None = None,
                  hand_on: bool = True):
    """Run one point and write its arrays into row ``r`` of ``rows`` (modal vectors padded;
    ``reduced``: ``rows`` as ``reduce_run`` takes them); return the state it hands on (None:
    the next point starts from its own scene's; always None without ``hand_on``)."""
    n = scene.beam.modes
    period = 2.0 * math.pi / scene.forcing.omega
    tr, rec = settings.transient_periods, settings.record_periods
    times = strobe_times(scene.forcing.omega, tr, rec)
    eta = deta = None
    if state is not None:
        eta, deta = _fit(state[0], n), _fit(state[1], n)
        model = _model_for_state(model, scene, eta, deta)
    run, impacts_total, res, batched = _run(model, scene, (tr + rec) * period, tr * period,
                                            times, eta, deta, runners, settings.stability)
    modes = PointModes(model.active, model.phi_impact, model.omega, n)
    sampling = Sampling(float(period), int(tr), int(rec), int(settings.max_period),
                        float(settings.tolerance))
    if reduced is not None and batched:      # every argument of one type: see _REDUCE
        status = _REDUCE.call(None, run, modes, sampling, reduced, r)
    else:
        status = reduce_run(run, modes, sampling, _point_rows(rows) if reduced is None
                            else reduced, r)
    rows["impacts_total"][r] = impacts_total
    if settings.stability:
        found = point_stability(model, scene, res, int(rows["orbit_period"][r]), tr, rec,
                                status)
        for key, value in found.items():
            if key in MULTIPLIER_KEYS:
                rows[key][r, :value.shape[0]] = value
            else:
                rows[key][r] = value
    # the state handed to the next point of a continuation chain (forcing phase zero): the
    # end state, or the last sample of a run that stopped early
    if not hand_on:
        return None
    if status == st.OK:
        return rows["eta_final"][r, :n].copy(), rows["eta_dot_final"][r, :n].copy()
    k = run.samples.shape[0]
    if k and np.all(np.isfinite(run.samples[k - 1])):
        na = model.active.size
        ce, cd = np.zeros(n), np.zeros(n)
        ce[model.active] = run.samples[k - 1, :na]
        cd[model.active] = run.samples[k - 1, na:]
        return ce, cd
    return (eta, deta) if state is not None else None


_REDUCE = DirectCalls(reduce_run)
"""``reduce_run`` of a batched run into a chunk's rows, called directly: the rows are
``_blank_rows``', the run a ``BatchRunner``'s, the modes a Model's and the sampling built
above, all of one type whatever the point (``tests/test_stream.py`` checks the runs')."""


def _run(model, scene: Scene, t_end: float, t_record: float, times, eta, deta,
         runners: dict | None, full: bool):
    """The point's run: (RunView, impacts in total, its RunResult or None, whether the
    chunk's ``BatchRunner`` made it).  Batched runs (the closed-form methods, in a chunk)
    come as a view of the runner's buffers unless ``full`` asks for the RunResult (the
    stability analysis reads it)."""
    batched = runners is not None and scene.solver.method in EXACT_METHODS
    if batched:
        runner = runners.get(scene.solver)
        if runner is None:
            runner = runners[scene.solver] = BatchRunner(scene)
        if not full:
            return (*runner.run_view(model, t_end, t_record, times, eta, deta), None, True)
        res = runner.run(model, t_end, t_record, times, eta, deta)
    else:
        res = run_model(model, scene, t_end, eta=eta, deta=deta, t_record=t_record,
                        sample_times=times, energy_audit=False)
    act = model.active
    return (RunView(res.samples, res.impacts, res.eta[act], res.deta[act], res.t_reached,
                    res.status), res.impacts_total, res, batched)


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


@functools.lru_cache(maxsize=8)
def _period_numbers(transient: int, record: int) -> np.ndarray:
    """k = transient ... transient + record - 1 (read-only: shared by a sweep's points)."""
    k = np.arange(transient, transient + record, dtype=np.float64)
    k.flags.writeable = False
    return k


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


def _blank_rows(settings: _Settings, n_modes: int, count: int, status: int = NOT_RUN) -> dict:
    """The arrays of ``count`` points at the values of a point not run (or, with another
    ``status``, of a point that failed): NaN samples, no orbit; strings as objects."""
    rec = settings.record_periods
    rows = dict(
        status=np.full(count, status, dtype=np.int64), strobe=np.full((count, rec, 2), np.nan),
        impacts=np.full((count, rec), np.nan), max_impact_velocity=np.full((count, rec), np.nan),
        orbit_period=np.zeros(count, dtype=np.int64),
        orbit_impacts=np.full(count, -1, dtype=np.int64), periods_reached=np.zeros(count),
        impacts_total=np.zeros(count, dtype=np.int64),
        **{key: np.full((count, n_modes), np.nan) for key in
           ("eta_last", "eta_dot_last", "eta_final", "eta_dot_final")})
    if settings.stability:
        rows.update({key: np.full((count, 2 * n_modes), np.nan) for key in MULTIPLIER_KEYS})
        rows.update(max_multiplier=np.full(count, np.nan), stable=np.full(count, -1),
                    lyapunov_max=np.full(count, np.nan), lyapunov_method=np.zeros(count, dtype=np.int64),
                    stability_message=np.full(count, "", dtype=object))
    rows.update(wall_time=np.full(count, np.nan), pid=np.full(count, -1, dtype=np.int64),
                message=np.full(count, "", dtype=object), carry_valid=np.zeros(count, dtype=bool),
                carry_eta=np.zeros((count, n_modes)), carry_deta=np.zeros((count, n_modes)))
    return rows


def _point_rows(rows: dict) -> PointRows:
    """The arrays of ``rows`` that ``kernels.strobe.reduce_run`` writes."""
    return PointRows(rows["strobe"], rows["impacts"], rows["max_impact_velocity"],
                     rows["status"], rows["orbit_period"], rows["orbit_impacts"],
                     rows["periods_reached"], rows["eta_last"], rows["eta_dot_last"],
                     rows["eta_final"], rows["eta_dot_final"])


def _settings(spec: BifurcationSpec) -> _Settings:
    return _Settings(spec.transient_periods, spec.record_periods, spec.max_period,
                     spec.tolerance, spec.stability)


def unfinished_points(spec: BifurcationSpec, n_modes: int, count: int) -> dict:
    """The arrays of ``count`` points not run yet (status ``not_run``), as ``compute_points``
    returns them: what a streamed file holds for a point until it is written."""
    return _finished(_blank_rows(_settings(spec), n_modes, count))


def _finished(rows: dict) -> dict:
    """Strings as numpy string arrays (what checkpoints store)."""
    for key in ("message", "stability_message"):
        if key in rows:
            rows[key] = np.array(rows[key].tolist(), dtype=str)
    return rows


def compute_points(spec: BifurcationSpec, n_modes: int, pieces) -> dict:
    """Run the pieces of one chunk: ((point ids, chained?, start state), ...) -> per-point
    arrays, modal vectors padded to ``n_modes``.  One Model per distinct model and one
    ``BatchRunner`` per solver table serve the whole chunk.  A point that raises gets status
    ``error`` and the chunk goes on."""
    settings = _settings(spec)
    count = sum(len(p[0]) for p in pieces)
    rows = _blank_rows(settings, n_modes, count)
    reduced = _point_rows(rows)
    models = PointModels()
    runners = {}
    scene_of = point_scenes(spec)
    r = 0
    for ids, chained, start in pieces:
        state = start
        for pid in ids:
            t0 = time.perf_counter()
            given = state if chained else None
            try:
                scene = scene_of(pid)
                state = _reduce_point(rows, r, scene, models.get(scene), settings, given,
                                      runners, reduced, hand_on=chained)
                if rows["status"][r] != st.OK:
                    rows["message"][r] = st.MESSAGES.get(int(rows["status"][r]), "")
            except Exception as exc:  # one bad point never stops the sweep
                _reset_row(rows, r, settings, n_modes)
                rows["message"][r] = f"{type(exc).__name__}: {exc}"
                state = given
            rows["wall_time"][r] = time.perf_counter() - t0
            rows["pid"][r] = pid
            if chained and state is not None:
                rows["carry_valid"][r] = True
                rows["carry_eta"][r, :min(n_modes, state[0].shape[0])] = state[0][:n_modes]
                rows["carry_deta"][r, :min(n_modes, state[1].shape[0])] = state[1][:n_modes]
            r += 1
    return _finished(rows)


def _reset_row(rows: dict, r: int, settings: _Settings, n_modes: int) -> None:
    """Row ``r`` back to the values of a point that failed (status ``error``)."""
    blank = _blank_rows(settings, n_modes, 1, ERROR)
    for key, values in blank.items():
        rows[key][r] = values[0]


MULTIPLIER_KEYS = ("multiplier_abs", "multiplier_arg", "uncoupled_multiplier_abs",
                   "uncoupled_multiplier_arg")


def _warm_reduction() -> None:
    """Compile ``reduce_run`` for the argument types a point gives it, on a dummy run."""
    settings = _Settings(0, 2, 1, 1e-6, False)
    run = RunView(np.zeros((2, 2)), np.zeros((0, N_IMPACT_FIELDS)), np.zeros(1), np.zeros(1),
                  0.0, st.OK)
    reduce_run(run, PointModes(np.zeros(1, dtype=np.int64), np.ones(1), np.ones(1), 1),
               Sampling(1.0, 0, 2, 1, 1e-6), _point_rows(_blank_rows(settings, 1, 1)), 0)


def warm_kernels(spec: BifurcationSpec) -> None:
    """Compile (or load) the kernels once in the parent before workers start (the first
    point's scene stands for all: a sweep changes values, not the method), the tangent
    kernels too when the sweep computes stability -- on a cold cache in a second process
    while the driver compiles here (``compile_alongside``); then they load from the cache."""
    scene = point_scene(spec, 0)
    tangents = (compile_alongside(_warm_stability, (scene,), "the stability kernels",
                                  trigger="vibroimpact.kernels.exact")
                if spec.stability else contextlib.nullcontext())
    with tangents:
        compile_kernels(scene)
        _warm_reduction()
    if spec.stability:
        _warm_stability(scene)


def _warm_stability(scene: Scene) -> None:
    """Compile (or load) the tangent kernels for the scene (``stability.compile_kernels``)."""
    stab.compile_kernels(prepare(scene), scene)
