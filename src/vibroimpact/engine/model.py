"""Model building: a validated Scene becomes the arrays and constants every kernel takes.

``prepare`` is the one place that reads a Scene for the kernels (once per scene): modal
frequencies, shapes, forcing, the impact or contact law with all its parameters, and the
held-beam or penalty-contact system.  The kernels never see a Scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from .. import modal
from ..kernels.impact import LAW_CODES, PENALTY
from ..scene import Scene
from .contact import contact_system
from .held import StickSystem, stick_system
from .memo import IdentityCache

MODEL_TABLES = ("beam", "obstacle", "forcing", "initial")
"""The scene tables ``prepare`` reads: the solver and output settings do not shape a Model."""
MODEL_CACHE_SIZE = 8
MODEL_CACHE_BYTES = 256 * 2**20
"""The Models ``prepare_cached`` keeps: at most 8, and 256 MiB of arrays in all (a 2000-mode
Model alone is ~80 MiB)."""

@dataclass(frozen=True)
class Model:
    """Everything a kernel needs, for the modes that are actually simulated."""

    n_modes: int                 # modes of the scene
    active: np.ndarray           # indices (0-based) of the simulated modes
    omega: np.ndarray
    decay: np.ndarray            # zeta * omega
    omega_d: np.ndarray          # omega * sqrt(1 - zeta^2)
    phi_impact: np.ndarray
    modal_force: np.ndarray      # phi_j(x_f) F
    forcing_omega: float
    forced: bool
    law_code: int
    restitution: float
    collocation: np.ndarray      # (n, n) velocity map, or (0, 0) for the impulse law
    unit_velocity: float         # U = sum phi_j(x_i)^2 (over all scene modes)
    eta0: np.ndarray             # initial state, all scene modes
    deta0: np.ndarray
    stick: StickSystem           # the held beam (sticking phase), or the penalty contact phase
    stiffness: float = 0.0       # penalty: K (0 for the other laws)
    exponent: float = 1.0        # penalty: force K d^exponent (1: linear, 1.5: Hertz)
    contact_damping: float = 0.0  # penalty: Hunt-Crossley factor (force K d^e (1 + c d'))

    @cached_property
    def damped(self) -> bool:
        """Modal damping on: the energy audit has dissipation to integrate (kept: a sweep's
        point asks it of every run)."""
        return bool(self.decay.max() > 0.0)

    @property
    def penalty(self) -> bool:
        """A penalty contact phase instead of an impact map."""
        return self.law_code == PENALTY

    @property
    def dropped(self):
        """1-based numbers of the modes left out because nothing can excite them."""
        mask = np.ones(self.n_modes, dtype=bool)
        mask[self.active] = False
        return (np.flatnonzero(mask) + 1).tolist()

    def energy(self, eta, deta):
        return modal.energy(eta, deta, self.omega)


def initial_modal_state(scene: Scene):
    """(eta0, deta0) for all scene modes: given modal arrays, or the exact sine-series map."""
    n = scene.beam.modes
    ini = scene.initial
    eta0 = (np.array(ini.modal_displacement, dtype=np.float64) if ini.modal_displacement is not None
            else modal.sine_series_to_modal(ini.displacement, n))
    deta0 = (np.array(ini.modal_velocity, dtype=np.float64) if ini.modal_velocity is not None
             else modal.sine_series_to_modal(ini.velocity, n))
    return eta0, deta0


def prepare(scene: Scene, reduce: bool = True) -> Model:
    """Build the kernel arrays of a scene, dropping the modes nothing can excite.

    ``reduce=False`` keeps every mode (the tests check that both give the same result).
    Reads only the tables in ``MODEL_TABLES``.
    """
    n = scene.beam.modes
    omega_all = modal.frequencies(n)
    phi_i_all = modal.mode_shapes(scene.obstacle.x, n)
    forcing = scene.forcing
    forced = forcing.amplitude != 0.0 and forcing.omega > 0.0
    force_all = modal.mode_shapes(forcing.x, n) * forcing.amplitude if forced else np.zeros(n)
    eta0, deta0 = initial_modal_state(scene)
    law = scene.obstacle.law
    coupled = law == "collocation"
    active = np.flatnonzero(modal.excitable_modes(phi_i_all, force_all, eta0, deta0,
                                                  coupled or not reduce))
    if active.size == 0:       # nothing moves and nothing can push: keep mode 1 for shape
        active = np.array([0])
    zeta = scene.beam.damping
    omega = np.ascontiguousarray(omega_all[active])
    phi_active = np.ascontiguousarray(phi_i_all[active])
    force_active = np.ascontiguousarray(force_all[active])
    colloc = (modal.collocation_matrix(scene.obstacle.points, scene.obstacle.x, n,
                                       scene.obstacle.restitution)
              if coupled else np.zeros((0, 0)))
    return Model(
        n_modes=n, active=active, omega=omega, decay=zeta * omega,
        omega_d=omega * math.sqrt(1.0 - zeta * zeta),
        phi_impact=phi_active, modal_force=force_active,
        forcing_omega=float(forcing.omega), forced=bool(forced and np.any(force_all[active] != 0.0)),
        law_code=LAW_CODES[law], restitution=float(scene.obstacle.restitution),
        collocation=np.ascontiguousarray(colloc),
        unit_velocity=math.fsum(phi_i_all**2),   # correctly rounded: N-independent for zero terms
        eta0=eta0, deta0=deta0,
        stick=(contact_system(phi_active, omega, zeta, force_active, scene.obstacle.stiffness)
               if law == "penalty" else stick_system(phi_active, omega, zeta, force_active)),
        stiffness=float(scene.obstacle.stiffness) if law == "penalty" else 0.0,
        exponent=float(scene.obstacle.exponent),
        contact_damping=float(scene.obstacle.contact_damping),
    )


def model_bytes(model: Model) -> int:
    """The memory a Model's arrays take (its own and its held or contact system's)."""
    parts = [getattr(part, f.name) for part in (model, model.stick) for f in fields(part)]
    return sum(a.nbytes for a in parts if isinstance(a, np.ndarray))


_MODELS = IdentityCache(MODEL_CACHE_SIZE, weigh=model_bytes, budget=MODEL_CACHE_BYTES)


def prepare_cached(scene: Scene) -> Model:
    """``prepare(scene)``, built once per set of model tables (``MODEL_TABLES``, by identity)
    and shared by the calls that follow: what ``simulate`` uses, so that repeated calls on one
    scene, or on copies with other solver or output settings, skip the build.  The Model's
    arrays are shared: read them, never write them."""
    return _MODELS.get(tuple(getattr(scene, name) for name in MODEL_TABLES),
                       lambda: prepare(scene))


POINT_MODELS = 64
"""Distinct Models a ``PointModels`` keeps (a sweep's chunk rarely needs more than a few)."""


class PointModels:
    """The Models of many scenes that differ in a few values (the points of a sweep), each
    built once per distinct set of the tables that shape it.

    ``prepare`` reads the forcing frequency only as a scalar (when it is > 0), so scenes
    that differ only there share one build: the Model is the same but for ``forcing_omega``.
    Every Model returned equals ``prepare(scene)`` exactly."""

    def __init__(self):
        self._built: dict = {}
        self._seen: dict = {}

    def get(self, scene: Scene) -> Model:
        f = scene.forcing
        # a sweep's points share the tables it does not sweep: found by identity first (the
        # tables are kept with the Model, so their ids stay theirs), else by value
        seen = (id(scene.beam), id(scene.obstacle), id(scene.initial), f.amplitude, f.x,
                f.omega > 0.0)
        found = self._seen.get(seen)
        if found is None:
            if len(self._seen) >= 4 * POINT_MODELS:
                self._seen.clear()
            found = self._seen[seen] = (self._by_value(scene), scene.beam, scene.obstacle,
                                        scene.initial)
        model = found[0]
        if model.forcing_omega != f.omega:
            model = _with_forcing_omega(model, float(f.omega))
        return model

    def _by_value(self, scene: Scene) -> Model:
        f = scene.forcing
        key = (scene.beam, scene.obstacle, scene.initial, f.amplitude, f.x, f.omega > 0.0)
        model = self._built.get(key)
        if model is None:
            if len(self._built) >= POINT_MODELS:
                self._built.clear()
            model = self._built[key] = prepare(scene)
            model.damped       # cached before the copies below share the Model's fields
        return model


def _with_forcing_omega(model: Model, omega: float) -> Model:
    """``dataclasses.replace(model, forcing_omega=omega)`` without its keyword call (a third
    of a short sweep point's Python time): the same fields, one changed."""
    copy = object.__new__(Model)
    copy.__dict__.update(model.__dict__)
    object.__setattr__(copy, "forcing_omega", omega)
    return copy
