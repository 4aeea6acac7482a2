"""The resumable drive loop every method shares, and the raw result of one run.

A driver kernel runs until t_end or a status; when its impact buffer fills it returns
CAPACITY with the state where it stopped, and ``drive`` grows the buffer and calls it again,
summing the counters (named in ``kernels.records``) into one ``RunResult``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kernels import records as rec
from ..kernels import status as st
from ..scene import Scene
from .model import Model

INITIAL_IMPACT_CAPACITY = 256


@dataclass
class RunResult:
    """Raw arrays of one run (active modes only in ``samples``; full modes in eta/deta)."""

    status: int
    t_reached: float
    impacts: np.ndarray          # (m, 8): IMPACT_FIELDS
    impacts_total: int           # including those before t_record
    sticks: np.ndarray           # (s, 4): STICK_FIELDS
    samples: np.ndarray          # (k, 2 n_active): eta then eta' at the sample times reached
    eta: np.ndarray              # (n_modes,) state at t_reached
    deta: np.ndarray
    steps: int
    root_iterations: int
    work_force: float            # energy audit (NaN when not computed)
    energy_damped: float
    graze_iterations: int
    min_impact_velocity: float
    grazing_margin: float
    energy_lost: float
    rejected_steps: int = 0      # adaptive integrators: steps rejected by the error control
    energy_stored: float = 0.0   # penalty: spring energy at t_reached (nonzero if in contact)

    @property
    def status_name(self):
        return st.NAMES[self.status]


SUMMED_COUNTERS = ("impacts", "steps", "rejected_steps", "root_iterations", "graze_iterations",
                   "energy_lost", "work_force", "energy_damped")
"""Kernel counters that add up over the resumed calls of one run."""
_SUMMED = tuple(rec.COUNTER_NAMES.index(name) for name in SUMMED_COUNTERS)
_IMPACTS, _STEPS, _REJECTED = (SUMMED_COUNTERS.index(name)
                               for name in ("impacts", "steps", "rejected_steps"))
_DEFAULTS = np.array(rec.COUNTER_DEFAULTS)
_NO_SAMPLES = np.zeros(0)


def drive(model: Model, scene: Scene, call, *, eta=None, deta=None, t_start=0.0,
          sample_times=None, max_impacts=None, audit=True) -> RunResult:
    """The loop every driver shares: state of the active modes in, ``call`` the kernel, the
    impact buffer grown (x4) and the run resumed while it returns CAPACITY, one RunResult out.

    ``call(e, d, t, sample_times, samples, impacts, sticks, impacts_left, steps_left,
    counters) -> status`` runs the kernel from (e, d) at t, updating them in place; the
    counters (``kernels.records.COUNTER_NAMES``) are reset to their defaults before each call.
    """
    solver = scene.solver
    act = model.active
    e = np.ascontiguousarray((model.eta0 if eta is None else eta)[act], dtype=np.float64)
    d = np.ascontiguousarray((model.deta0 if deta is None else deta)[act], dtype=np.float64)
    times = (_NO_SAMPLES if sample_times is None
             else np.ascontiguousarray(sample_times, dtype=np.float64))
    if not times.flags.writeable:        # the one array type the kernels are compiled for
        times = times.copy()
    samples = np.full((times.size, 2 * act.size), np.nan)
    max_impacts = solver.max_impacts if max_impacts is None else int(max_impacts)
    impacts, sticks = [], []
    counters = _DEFAULTS.copy()
    totals = [0.0] * len(_SUMMED)
    k = 0
    min_v = margin = math.inf
    t = float(t_start)
    capacity = max(1, min(INITIAL_IMPACT_CAPACITY, max_impacts))
    while True:
        buf = np.empty((capacity, rec.N_IMPACT_FIELDS))
        stick_buf = np.empty((capacity, rec.N_STICK_FIELDS))
        counters[:] = _DEFAULTS
        code = call(e, d, t, times[k:], samples[k:], buf, stick_buf,
                    max_impacts - int(totals[_IMPACTS]),
                    solver.max_steps - int(totals[_STEPS] + totals[_REJECTED]), counters)
        c = counters.tolist()        # Python floats: cheaper to read than numpy scalars
        impacts.append(buf[: int(c[rec.RECORDED])].copy())
        sticks.append(stick_buf[: int(c[rec.STICKS])].copy())
        totals = [total + c[i] for total, i in zip(totals, _SUMMED)]
        k += int(c[rec.SAMPLES])
        min_v = min(min_v, c[rec.MIN_IMPACT_VELOCITY])
        margin = min(margin, c[rec.GRAZING_MARGIN])
        t = c[rec.T_REACHED]
        if code != st.CAPACITY:
            break
        capacity = min(4 * capacity, 1 << 24)
    counts = dict(zip(SUMMED_COUNTERS, totals), t_reached=t, min_impact_velocity=min_v,
                  grazing_margin=margin, energy_stored=c[rec.ENERGY_STORED])
    return run_result(model, int(code), counts, _joined(impacts), _joined(sticks), samples[:k],
                      e, d, audit)


def run_result(model: Model, code: int, counts: dict, impacts, sticks, samples, e, d,
               audit: bool) -> RunResult:
    """The RunResult of a run: ``counts`` the counters by name (summed over resumed calls),
    (e, d) the end state of the active modes; the energy audit's tallies NaN where it was off
    and had something to measure."""
    eta_full = np.zeros(model.n_modes)
    deta_full = np.zeros(model.n_modes)
    eta_full[model.active] = e
    deta_full[model.active] = d
    return RunResult(
        status=code, t_reached=float(counts["t_reached"]), impacts=impacts,
        impacts_total=int(counts["impacts"]), sticks=sticks, samples=samples, eta=eta_full,
        deta=deta_full, steps=int(counts["steps"]), root_iterations=int(counts["root_iterations"]),
        graze_iterations=int(counts["graze_iterations"]),
        min_impact_velocity=float(counts["min_impact_velocity"]),
        grazing_margin=float(counts["grazing_margin"]), energy_lost=float(counts["energy_lost"]),
        work_force=(float(counts["work_force"]) if audit or not (model.forced or model.damped)
                    else math.nan),
        energy_damped=(float(counts["energy_damped"]) if audit or not model.damped
                       else math.nan),
        rejected_steps=int(counts["rejected_steps"]),
        energy_stored=float(counts["energy_stored"]),
    )


def _joined(parts: list) -> np.ndarray:
    """The rows of the resumed calls in one array."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=0)
