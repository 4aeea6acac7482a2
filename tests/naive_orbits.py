"""The classic one-mode impact oscillator, written out independently of the package: its
period-1, one-impact orbits from the matching conditions and their Floquet multipliers from
the 2x2 saltation product (tests/test_stability.py compares the engine with them).

eta'' + 2 zeta omega eta' + omega^2 eta = b sin(Omega t) in flight, the stop at
eta = eta_s (phi(x_i) eta = 1), and at an impact eta' -> -R eta' (one mode: U = phi^2, so
the impulse law is Newton's restitution on the modal velocity).  The flight's homogeneous
flow is scipy's matrix exponential; the periodic particular solution is the complex phasor.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.optimize


class ImpactOscillator:
    def __init__(self, omega, zeta, b, forcing_omega, restitution, eta_stop):
        self.w, self.z, self.b, self.W, self.R, self.s = (omega, zeta, b, forcing_omega,
                                                          restitution, eta_stop)
        self.T = 2.0 * math.pi / forcing_omega
        self.A = np.array([[0.0, 1.0], [-omega**2, -2.0 * zeta * omega]])
        self.H = b / (omega**2 - forcing_omega**2 + 2j * zeta * omega * forcing_omega)

    def flow(self, h):
        return scipy.linalg.expm(self.A * h)

    def particular(self, t):
        """(p, p') of the periodic particular solution Im(H e^{i Omega t})."""
        e = self.H * np.exp(1j * self.W * t)
        return np.array([e.imag, (1j * self.W * e).imag])

    def _velocity(self, tau):
        """The impact velocity u > 0 (before the impact) that the first matching row gives."""
        p, dp = self.particular(tau)
        F = self.flow(self.T)
        return (F[0, 0] * (self.s - p) - F[0, 1] * dp - (self.s - p)) / (self.R * F[0, 1])

    def residual(self, tau):
        p, dp = self.particular(tau)
        F = self.flow(self.T)
        u = self._velocity(tau)
        return F[1, 0] * (self.s - p) + F[1, 1] * (-self.R * u - dp) - (u - dp)

    def state(self, tau, u, t):
        """State at tau + t (0 <= t <= T) of the flight leaving the stop at tau."""
        x0 = np.array([self.s, -self.R * u]) - self.particular(tau)
        return self.flow(t) @ x0 + self.particular(tau + t)

    def orbits(self, grid=4000):
        """Every period-1 one-impact orbit (tau in [0, T), u > 0, no penetration in flight):
        list of (tau, u)."""
        taus = np.linspace(0.0, self.T, grid + 1)
        r = np.array([self.residual(t) for t in taus])
        found = []
        for i in np.flatnonzero(np.sign(r[:-1]) * np.sign(r[1:]) < 0):
            tau = scipy.optimize.brentq(self.residual, taus[i], taus[i + 1], xtol=1e-15,
                                        rtol=1e-15, maxiter=200)
            u = self._velocity(tau)
            if u <= 0.0:
                continue
            ts = np.linspace(0.0, self.T, 2001)[1:-1]
            gaps = np.array([self.state(tau, u, t)[0] for t in ts]) - self.s
            if np.all(gaps < 0.0):
                found.append((tau, u))
        return found

    def multipliers(self, tau, u):
        """Eigenvalues of S Phi(T): the flight over one period, then the impact's saltation."""
        forcing = self.b * math.sin(self.W * tau)
        acc_minus = -2.0 * self.z * self.w * u - self.w**2 * self.s + forcing
        acc_plus = 2.0 * self.z * self.w * self.R * u - self.w**2 * self.s + forcing
        m = np.diag([1.0, -self.R])
        f_minus = np.array([u, acc_minus])
        f_plus = np.array([-self.R * u, acc_plus])
        n = np.array([1.0, 0.0])
        s = m + np.outer(f_plus - m @ f_minus, n) / (n @ f_minus)
        mu = np.linalg.eigvals(s @ self.flow(self.T))
        return mu[np.lexsort((-mu.imag, -np.abs(mu)))]

    def phase_zero_state(self, tau, u):
        """The orbit's state at forcing phase zero (t = T, i.e. t = 0 of the next period)."""
        return self.state(tau, u, self.T - tau)
