"""The ``exact`` and ``scan`` methods: the closed-form driver (kernels/exact.py) behind
``engine.run``.  ``scan`` is the same driver with fixed steps of ``solver.dt`` and only a sign
test at their ends, in place of the certified steps.

This is the one place that turns a Model into the driver's named constants
(kernels/exact_state.py): a swapped pair of floats cannot reach the kernel unnoticed."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..kernels.exact import run_exact
from ..kernels.exact_state import Law, Limits, Output, Quadrature, Stop, Tolerances
from ..kernels.flight import Modes
from ..kernels.records import (COUNTER_DEFAULTS, COUNTER_NAMES, IMPACTS, N_IMPACT_FIELDS,
                               N_STICK_FIELDS, RECORDED, SAMPLES, T_REACHED)
from ..kernels.status import CAPACITY
from ..kernels.stick import PackedSystem
from ..kernels.strobe import RunView
from ..scene import Scene
from .direct import DirectCalls, fingerprint
from .drive import INITIAL_IMPACT_CAPACITY, RunResult, drive, run_result
from .model import Model

GAUSS_LEGENDRE_MAX_NODES = 48


@lru_cache(maxsize=1)
def gauss_legendre_table(n_max=GAUSS_LEGENDRE_MAX_NODES):
    """Row n-1: the n Gauss-Legendre nodes and weights on [0, 1] (zero padded)."""
    x = np.zeros((n_max, n_max))
    w = np.zeros((n_max, n_max))
    for n in range(1, n_max + 1):
        xg, wg = np.polynomial.legendre.leggauss(n)
        x[n - 1, :n] = 0.5 * (xg + 1.0)
        w[n - 1, :n] = 0.5 * wg
    return x, w


def modal_tables(model: Model):
    """(Modes, PackedSystem): the modes and the held-beam or contact system of a Model as the
    kernels take them (the driver, and the tangent dynamics of ``engine.stability``)."""
    sk = model.stick
    return (
        Modes(omega=model.omega, decay=model.decay, omega_d=model.omega_d, b=model.modal_force,
              forcing_omega=float(model.forcing_omega), forced=bool(model.forced)),
        PackedSystem(vectors=sk.vectors, matrices=sk.matrices, touching=sk.touching,
                     basis=sk.basis, eta_star=sk.eta_star, l0=float(sk.l0), beta=float(sk.beta)),
    )


def driver_constants(model: Model, scene: Scene, audit: bool, audit_quadrature: bool = False):
    """(modes, packed_held, packed_contact, stop, law, tolerances, quadrature): the named
    tuples ``run_exact`` takes for a Model and the scene's solver settings (the Model's
    arrays, shared: kernels only read them).  The Model's held-beam or contact system goes
    to the slot of its law, None to the other, and the quadrature is None without the audit:
    those types choose the driver's specialisation (kernels/exact.py).
    ``audit_quadrature``: the audit's flight segments by Gauss-Legendre quadrature instead of
    in closed form (the tests' cross-check)."""
    solver = scene.solver
    modes, packed = modal_tables(model)
    quadrature = None
    if audit:
        gl_x, gl_w = gauss_legendre_table()
        quadrature = Quadrature(nodes=gl_x, weights=gl_w, closed_form=not audit_quadrature)
    return (
        modes,
        None if model.penalty else packed,
        packed if model.penalty else None,
        Stop(phi=model.phi_impact, unit_velocity=float(model.unit_velocity)),
        Law(code=int(model.law_code), restitution=float(model.restitution),
            collocation=model.collocation, penalty=model.penalty,
            stiffness=float(model.stiffness)),
        Tolerances(penetration=float(solver.penetration_tol), time_rtol=float(solver.time_rtol),
                   chatter_velocity=float(solver.chatter_velocity_tol),
                   grazing_window=float(solver.grazing_window),
                   scan_dt=float(solver.dt) if solver.method == "scan" else 0.0),
        quadrature,
    )


_DRIVER = DirectCalls(run_exact)
"""``run_exact`` called without numba's per-call dispatch: ``drive`` passes the state, the
buffers and the sample times as the one type each it compiles for (writable, C-contiguous
float64), so the constants' fingerprint is the key."""
_LAST_CONSTANTS: list = [None]


def _constants_of(model: Model, scene: Scene, audit: bool, audit_quadrature: bool):
    """``driver_constants`` and their fingerprint, kept for the last Model and solver
    settings asked for: a run repeated on one scene (``simulate`` in a loop, a benchmark)
    builds them once."""
    last = _LAST_CONSTANTS[0]
    if (last is not None and last[0] is model and last[1] == scene.solver
            and last[2] == (audit, audit_quadrature)):
        return last[3], last[4]
    constants = driver_constants(model, scene, audit, audit_quadrature)
    key = fingerprint(constants)
    _LAST_CONSTANTS[0] = (model, scene.solver, (audit, audit_quadrature), constants, key)
    return constants, key


def run_closed_form(model: Model, scene: Scene, t_end: float, *, eta=None, deta=None,
                    t_start=0.0, t_record=0.0, sample_times=None, max_impacts=None,
                    energy_audit=None, audit_quadrature=False) -> RunResult:
    """Run ``exact`` (or ``scan``) from (eta, deta) at t_start to t_end; see ``engine.run``
    (``audit_quadrature``: see ``driver_constants``)."""
    audit = scene.solver.energy_audit if energy_audit is None else bool(energy_audit)
    constants, key = _constants_of(model, scene, audit, audit_quadrature)

    def call(e, d, t, times, samples, buf, stick_buf, impacts_left, steps_left, counters):
        limits = Limits(float(t), float(t_end), float(t_record), int(impacts_left),
                        int(steps_left))
        out = Output(times, samples, buf, stick_buf, counters)
        return _DRIVER.call(key, *constants, limits, out, e, d)

    return drive(model, scene, call, eta=eta, deta=deta, t_start=t_start,
                 sample_times=sample_times, max_impacts=max_impacts, audit=audit)


BATCH_IMPACT_CAPACITY = INITIAL_IMPACT_CAPACITY
"""The batch's impact buffer: ``drive``'s first one, so that a run that fills it, done again
by ``drive``, stops and resumes where ``engine.run`` does: bit for bit the same result."""


class BatchRunner:
    """Runs of Models that share everything but the forcing frequency, one after another
    (a sweep's points): the driver's constants are built once per Model and its buffers
    reused, so a short run costs the kernel and a few microseconds, not a ``drive`` call.

    Energy audit off, samples at the given times, impacts before ``t_record`` counted, not
    recorded.  A run that fills the impact buffer is done again through ``run_closed_form``,
    so every result is ``engine.run``'s, bit for bit.  The driver is called without numba's
    per-call dispatch (``DirectCalls``): the runner builds every argument but the constants
    itself, and takes the sample times as the one type it compiles for (C-contiguous,
    writable float64, copied otherwise), so the constants' fingerprint is the key."""

    def __init__(self, scene: Scene):
        self._scene = scene
        self._model = None
        capacity = max(1, min(BATCH_IMPACT_CAPACITY, scene.solver.max_impacts))
        self._impacts = np.empty((capacity, N_IMPACT_FIELDS))
        self._sticks = np.empty((capacity, N_STICK_FIELDS))
        self._counters = np.array(COUNTER_DEFAULTS)
        self._samples = np.empty((0, 0))
        self._max_impacts = int(scene.solver.max_impacts)
        self._max_steps = int(scene.solver.max_steps)
        self._driver = DirectCalls(run_exact)

    def _constants(self, model: Model):
        if self._model is None or model.stick is not self._model.stick or not (
                model.modal_force is self._model.modal_force):
            self._tuples = driver_constants(model, self._scene, False)
            self._types = fingerprint(self._tuples)
            self._model = model
            n = model.active.size
            self._eta = np.empty(n)
            self._deta = np.empty(n)
        modes = self._tuples[0]
        if modes.forcing_omega != model.forcing_omega:
            modes = Modes(modes.omega, modes.decay, modes.omega_d, modes.b,
                          float(model.forcing_omega), modes.forced)
        return (modes,) + self._tuples[1:]

    def run(self, model: Model, t_end: float, t_record: float, sample_times: np.ndarray,
            eta=None, deta=None) -> RunResult:
        """One run from (eta, deta) (full-mode arrays; the Model's own state if None) at 0."""
        e, d, samples, code = self._call(model, t_end, t_record, sample_times, eta, deta)
        if code == CAPACITY:
            return self._redo(model, t_end, t_record, sample_times, eta, deta)
        counts = dict(zip(COUNTER_NAMES, self._counters.tolist()))
        return run_result(model, int(code), counts,
                          self._impacts[: int(counts["recorded"])].copy(),
                          self._sticks[: int(counts["sticks"])].copy(),
                          samples[: int(counts["samples"])].copy(), e.copy(), d.copy(),
                          audit=False)

    def run_view(self, model: Model, t_end: float, t_record: float, sample_times: np.ndarray,
                 eta=None, deta=None) -> tuple[RunView, int]:
        """``run``'s run as (RunView, impacts in total), without the RunResult: the view's
        arrays are the runner's buffers, valid until its next run (a sweep point reduces
        them at once), and its end state that of the simulated modes."""
        e, d, samples, code = self._call(model, t_end, t_record, sample_times, eta, deta)
        if code == CAPACITY:
            res = self._redo(model, t_end, t_record, sample_times, eta, deta)
            return (RunView(res.samples, res.impacts, res.eta[model.active],
                            res.deta[model.active], res.t_reached, res.status),
                    res.impacts_total)
        counters = self._counters
        return (RunView(samples[: int(counters[SAMPLES])],
                        self._impacts[: int(counters[RECORDED])], e, d,
                        float(counters[T_REACHED]), int(code)),
                int(counters[IMPACTS]))

    def _call(self, model: Model, t_end, t_record, sample_times, eta, deta):
        """The driver's call into the runner's buffers: (end state of the simulated modes,
        samples buffer, status); the counters in ``self._counters``."""
        if not (sample_times.dtype == np.float64 and sample_times.flags.c_contiguous
                and sample_times.flags.writeable):
            sample_times = np.array(sample_times, dtype=np.float64)   # the one type compiled
        constants = self._constants(model)       # (re)sets the key when the Model changes
        act = model.active
        e, d = self._eta, self._deta
        (model.eta0 if eta is None else eta).take(act, out=e)
        (model.deta0 if deta is None else deta).take(act, out=d)
        samples = self._samples
        if samples.shape != (sample_times.size, 2 * act.size):
            samples = self._samples = np.empty((sample_times.size, 2 * act.size))
        limits = Limits(0.0, float(t_end), float(t_record), self._max_impacts, self._max_steps)
        out = Output(sample_times, samples, self._impacts, self._sticks, self._counters)
        code = self._driver.call(self._types, *constants, limits, out, e, d)
        return e, d, samples, code

    def _redo(self, model: Model, t_end, t_record, sample_times, eta, deta) -> RunResult:
        """A run that filled the impact buffer, done again by ``drive`` (which resumes)."""
        return run_closed_form(model, self._scene, t_end, eta=eta, deta=deta,
                               t_record=t_record, sample_times=sample_times,
                               energy_audit=False)
