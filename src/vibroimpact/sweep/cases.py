"""Timing cases: per (law, modes) the exact reference run, then every (method, rung) once
untimed (warm-up, counts and errors against the reference) and ``repeats`` times timed."""

from __future__ import annotations

import math
import time

import numpy as np

from .. import modal
from ..engine import compile_kernels, prepare
from ..engine import run as run_model
from ..kernels import status as st
from ..kernels.records import IMPACT_COLUMNS
from ..scene import Scene
from .spec import ERROR
from .timing import NO_SETTING, TimingSpec, reference_scene, timing_scene

IMPACT_TIME = IMPACT_COLUMNS["impact_time"]
VELOCITY_BEFORE = IMPACT_COLUMNS["velocity_before"]
VELOCITY_AFTER = IMPACT_COLUMNS["velocity_after"]
COUNTS = ("impacts", "steps", "rejected_steps")
ERRORS = ("error", "impact_time_error", "missed_impacts", "extra_impacts", "state_error",
          "energy_error")
FLOORS = {"error_floor": "error", "impact_time_error_floor": "impact_time_error",
          "state_error_floor": "state_error", "energy_error_floor": "energy_error"}
"""Each error floor and the error measure it is of."""
FLOOR_ULPS = (1.0, -2.0)
FLOOR_NOTE = ("eta_j(0) + k eps max(|eta_j(0)|, 1) and eta_j'(0) (1 + k eps) for the simulated "
              f"modes, k in {FLOOR_ULPS}, eps = 2^-52")
"""The perturbed initial states of the error floor (additive on the displacements, so a beam
starting at rest is perturbed too)."""


def impact_errors(ref: np.ndarray, got: np.ndarray) -> tuple[float, float, float, float]:
    """(impact_time_error, missed_impacts, extra_impacts, state_error) of impacts ``got``
    against ``ref`` (rows of IMPACT_FIELDS: time, v-, v+, ...; times increasing).

    Impacts are matched as mutual nearest neighbours in time.  impact_time_error: max over
    the reference impacts of the distance to the nearest impact in ``got`` (0 without
    reference impacts, inf if ``got`` has none).  missed_impacts: reference impacts without a
    match; extra_impacts: impacts of ``got`` without one.  state_error: max over the matched
    pairs of |v+ - v+_ref| / max |v-_ref| (NaN without a pair or with max |v-_ref| = 0).
    """
    t_ref = np.asarray(ref[:, IMPACT_TIME], dtype=np.float64)
    t_got = np.asarray(got[:, IMPACT_TIME], dtype=np.float64)
    if t_ref.size == 0 or t_got.size == 0:
        time_error = 0.0 if t_ref.size == 0 else math.inf
        return time_error, float(t_ref.size), float(t_got.size), math.nan
    near = _nearest(t_ref, t_got)
    time_error = float(np.max(np.abs(t_got[near] - t_ref)))
    back = _nearest(t_got, t_ref)
    mutual = back[near] == np.arange(t_ref.size)
    matched = int(np.count_nonzero(mutual))
    missed, extra = float(t_ref.size - matched), float(t_got.size - matched)
    scale = float(np.max(np.abs(ref[:, VELOCITY_BEFORE])))
    if matched == 0 or scale == 0.0:
        return time_error, missed, extra, math.nan
    dv = np.abs(got[near[mutual], VELOCITY_AFTER] - ref[mutual, VELOCITY_AFTER])
    return time_error, missed, extra, float(np.max(dv)) / scale


def _nearest(a, b):
    """Index in b (sorted) of the nearest value to each a."""
    j = np.clip(np.searchsorted(b, a), 1, max(b.size - 1, 1))
    if b.size == 1:
        return np.zeros(a.size, dtype=np.int64)
    left = b[j - 1]
    return np.where(np.abs(a - left) <= np.abs(b[j] - a), j - 1, j)


def compute_cases(spec: TimingSpec, n_modes: int, pieces) -> dict:
    """Run the (law, modes) points of one chunk (``n_modes`` is unused: timing arrays have no
    mode dimension) -> stacked arrays over (method, setting[, repeat])."""
    laws, _, modes = (a.values for a in spec.axes)
    rows = []
    for ids, _, _ in pieces:
        for pid in ids:
            li, mi = divmod(pid, len(modes))
            rows.append(dict(pid=pid, **_point(spec, laws[li], modes[mi])))
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def _point(spec: TimingSpec, law: str, m: int) -> dict:
    """Every case of one (law, modes): the reference first, then each method and rung."""
    methods = spec.axes[1].values
    nm, ns = len(methods), spec.n_settings
    row = dict(wall_time=np.full((nm, ns, spec.repeats), np.nan),
               status=np.full((nm, ns), NO_SETTING, dtype=np.int64))
    row.update({k: np.full((nm, ns), -1, dtype=np.int64) for k in COUNTS})
    row.update({k: np.full((nm, ns), np.nan) for k in ERRORS})
    messages = np.full((nm, ns), "", dtype=object)
    ref, ref_note, times = _reference(spec, law, m)
    try:
        row.update(error_floors(ref, times))
    except Exception as exc:   # one bad floor never stops the sweep
        row.update({name: math.nan for name in FLOORS})
        ref_note = f"{ref_note}; " if ref_note else ""
        ref_note += f"error floor: {type(exc).__name__}: {exc}"
    for c, method in enumerate(methods):
        for r in range(spec.method_settings(method).rungs):
            message = ""
            try:
                message = _case(spec, timing_scene(spec, law, m, method, r), ref, times, row, c, r)
            except Exception as exc:
                row["status"][c, r] = ERROR
                message = f"{type(exc).__name__}: {exc}"
            if ref_note:
                message = f"{message}; {ref_note}" if message else ref_note
            messages[c, r] = message
    row["message"] = messages.astype(str)
    return row


def _reference(spec: TimingSpec, law: str, m: int):
    """(reference or None, note on why there is none, sample times) of one (law, modes).

    The reference is (scene, result, w at x_i at the samples, final energy, initial energy),
    kept only if the run reached t_end with status ok.
    """
    try:
        ref_scene = reference_scene(spec, law, m)
        t_end = ref_scene.solver.t_end
        times = np.linspace(0.0, t_end, spec.error_samples)
        ref_model, ref_res, w_ref = _stop_history(ref_scene, times)
        if not _finished(ref_res, t_end):
            return None, (f"exact reference stopped ({st.NAMES.get(ref_res.status, '?')}) "
                          f"at t = {ref_res.t_reached:.6g}: no errors"), times
        e_ref = _final_energy(ref_model, ref_res)
        e_init = float(modal.energy(ref_model.eta0, ref_model.deta0,
                                    modal.frequencies(ref_model.n_modes)))
        return (ref_scene, ref_res, w_ref, e_ref, e_init), "", times
    except Exception as exc:
        return None, f"exact reference: {type(exc).__name__}: {exc}", np.zeros(0)


def _case(spec: TimingSpec, scene: Scene, ref, times, row: dict, c: int, r: int) -> str:
    """One case into row[...][c, r]: the warm-up run (counts, status, errors), then the timed
    repeats (``prepare`` + the run, no samples, no energy audit).  Returns its message."""
    message = ""
    if ref is not None and scene == ref[0]:
        res, w = ref[1], ref[2]        # the reference was the warm-up
        model = None
    else:
        model, res, w = _stop_history(scene, times)   # warm-up, and errors
    row["impacts"][c, r] = res.impacts_total
    row["steps"][c, r] = res.steps
    row["rejected_steps"][c, r] = res.rejected_steps
    row["status"][c, r] = res.status
    if res.status != st.OK:
        message = st.MESSAGES.get(res.status, "")
    if ref is not None and _finished(res, scene.solver.t_end):
        errors = _errors(ref, model or prepare(scene), res, w)
        for name in ERRORS:
            row[name][c, r] = errors[name]
    for k in range(spec.repeats):
        t0 = time.perf_counter()
        run_model(prepare(scene), scene, scene.solver.t_end, energy_audit=False)
        row["wall_time"][c, r, k] = time.perf_counter() - t0
    return message


def _errors(ref, model, res, w) -> dict:
    """Every error measure of one finished run (its model, result, w at x_i at the sample
    times) against the reference."""
    _, ref_res, w_ref, e_ref, e_init = ref
    out = {"error": float(np.max(np.abs(w - w_ref)))}
    (out["impact_time_error"], out["missed_impacts"], out["extra_impacts"],
     out["state_error"]) = impact_errors(ref_res.impacts, res.impacts)
    diff = abs(_final_energy(model, res) - e_ref)
    denom = max(e_init, e_ref)
    out["energy_error"] = diff / denom if denom > 0.0 else (0.0 if diff == 0.0 else math.inf)
    return out


def error_floors(ref, times) -> dict:
    """The error floor of one (law, modes): each error measure of exact against itself
    started from the initial state perturbed by a few ulps (FLOOR_NOTE), max over the
    perturbations; NaN without a reference or if a perturbed run did not finish.  Not timed.
    """
    if ref is None:
        return {name: math.nan for name in FLOORS}
    scene = ref[0]
    model = prepare(scene)
    act = model.active
    found = {name: [] for name in FLOORS}
    for k in FLOOR_ULPS:
        eta, deta = model.eta0.copy(), model.deta0.copy()
        step = k * np.finfo(np.float64).eps
        eta[act] += step * np.maximum(np.abs(eta[act]), 1.0)
        deta[act] *= 1.0 + step
        res = run_model(model, scene, scene.solver.t_end, eta=eta, deta=deta,
                        sample_times=times, energy_audit=False)
        if not _finished(res, scene.solver.t_end):
            return {name: math.nan for name in FLOORS}
        errors = _errors(ref, model, res, res.samples[:, :act.size] @ model.phi_impact)
        for name, measure in FLOORS.items():
            found[name].append(errors[measure])
    return {name: float(np.max(values)) for name, values in found.items()}


def warm_cases(spec: TimingSpec) -> None:
    """Compile (or load) each method's kernel once in the parent before workers start, as
    ``points.warm_kernels`` does for bifurcation sweeps: one compile and one notice, not one
    per worker (exact is always warmed: it computes the reference)."""
    law, modes = spec.axes[0].values[0], spec.axes[2].values[0]
    for method in dict.fromkeys(("exact",) + tuple(spec.axes[1].values)):
        compile_kernels(timing_scene(spec, law, modes, method) if method in spec.axes[1].values
                        else reference_scene(spec, law, modes))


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
