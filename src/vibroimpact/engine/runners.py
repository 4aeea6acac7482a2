"""One table from method name to runner, and the two entry points built on it: ``run``
(arrays in, RunResult out; what sweeps call per point) and ``simulate`` (Scene in, Dataset
out; what users call)."""

from __future__ import annotations

import math

import numpy as np

from ..scene import EXACT_METHODS, INTEGRATOR_METHODS, Scene, with_value
from .closed_form import run_closed_form
from .dataset import simulation_dataset
from .drive import RunResult
from .integrators import run_integrator
from .model import Model, prepare_cached

RUNNERS = {**dict.fromkeys(EXACT_METHODS, run_closed_form),
           **dict.fromkeys(INTEGRATOR_METHODS, run_integrator)}
"""``solver.method`` -> the function that runs it (same arguments and result as ``run``)."""


def run(model: Model, scene: Scene, t_end: float, *, eta=None, deta=None, t_start=0.0,
        t_record=0.0, sample_times=None, max_impacts=None, energy_audit=None) -> RunResult:
    """Run the scene's method from (eta, deta) at t_start to t_end (full-mode state arrays).

    Impacts before ``t_record`` are counted but not recorded; ``sample_times`` get the modal
    state; ``energy_audit`` overrides ``solver.energy_audit`` (sweeps switch it off: they do
    not report the energy balance and it costs extra evaluations).
    """
    return RUNNERS[scene.solver.method](
        model, scene, t_end, eta=eta, deta=deta, t_start=t_start, t_record=t_record,
        sample_times=sample_times, max_impacts=max_impacts, energy_audit=energy_audit)


def compile_kernels(scene: Scene) -> None:
    """Compile (or load from numba's cache) the kernels of the scene's method, by running it
    over a tiny horizon: sweeps do this in the parent before starting workers, so a cold
    start compiles once, with one notice, instead of once in every worker."""
    period = 2.0 * math.pi / scene.forcing.omega if scene.forcing.omega > 0 else 1.0
    run(prepare_cached(scene), scene, 1e-3 * period, sample_times=np.zeros(1),
        energy_audit=False)


def simulate(scene: Scene, t_end: float | None = None, method: str | None = None):
    """Simulate a scene and return its Dataset (impacts, sticking intervals, final state,
    energy balance; samples when ``output.sample_dt`` is set)."""
    if t_end is not None:
        scene = with_value(scene, "solver.t_end", t_end)
    if method is not None:
        scene = with_value(scene, "solver.method", method)
    model = prepare_cached(scene)
    t_end = scene.solver.t_end
    times = None
    if scene.output.sample_dt is not None:
        count = int(math.floor(t_end / scene.output.sample_dt + 1e-9)) + 1
        times = np.arange(count) * scene.output.sample_dt
    result = run(model, scene, t_end, sample_times=times)
    return simulation_dataset(scene, model, result, times)
