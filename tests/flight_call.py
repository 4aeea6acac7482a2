"""The compiled flight propagator called from Python with plain arguments (a test helper:
the kernels take a flight model and output arrays)."""

import math

import numpy as np

from vibroimpact.kernels.flight import Modes, flight_model, flight_state, forcing_phase


def flight_state_py(h, t0, eta0, deta0, omega, zeta, b, forcing_omega):
    """(eta, deta) after h from (eta0, deta0) at t0, as new arrays."""
    omega = np.ascontiguousarray(omega, dtype=np.float64)
    decay = zeta * omega
    omega_d = omega * math.sqrt(1.0 - zeta * zeta)
    eta = np.empty_like(omega)
    deta = np.empty_like(omega)
    b = np.ascontiguousarray(b, dtype=np.float64)
    forced = bool(forcing_omega > 0.0 and np.any(b != 0.0))
    flight = flight_model(Modes(omega, decay, omega_d, b, float(forcing_omega), forced))
    flight_state(float(h), forcing_phase(float(forcing_omega), float(t0)),
                 np.ascontiguousarray(eta0, dtype=np.float64),
                 np.ascontiguousarray(deta0, dtype=np.float64), flight, eta, deta)
    return eta, deta
