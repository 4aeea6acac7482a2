"""What the model's numbers mean: names, symbols and how each is made dimensionless.

One table serves the datasets (``long_name`` of a swept coordinate), the figures (axis labels
in matplotlib mathtext) and the conversion to SI units (:mod:`vibroimpact.units`).

The model is dimensionless (Eq. 3-4 of the seed paper). With L the beam's length, EI its
bending stiffness, rho A its mass per unit length and d the gap between the beam at rest and
the stop, the scales are::

    x = L x^          w = d w^          t = T t^,   T = sqrt(rho A L^4 / EI)

so ``omega_1^ = pi^2`` is the first natural frequency ``pi^2 / T``, a point force is
``F = F^ EI d / L^3``, a point spring ``K = K^ EI / L^3`` and an energy ``E = E^ EI d^2 / L^3``.
"""

from __future__ import annotations

from typing import NamedTuple


class Quantity(NamedTuple):
    """A named model quantity: its CF ``long_name``, a plain-text and a mathtext symbol, and
    its scale kind (a key of :data:`SCALES`)."""

    long_name: str
    symbol: str
    tex: str
    scale: str = "none"


SCALES = {
    "none": ("1", "dimensionless in the model and in SI"),
    "length": ("m", "x = L x^ (position along the beam)"),
    "displacement": ("m", "w = d w^ (the gap d scales the deflection)"),
    "time": ("s", "t = T t^, T = sqrt(rho A L^4 / EI)"),
    "frequency": ("rad s-1", "omega = omega^ / T"),
    "velocity": ("m s-1", "v = v^ d / T"),
    "force": ("N", "F = F^ EI d / L^3 (a point force)"),
    "stiffness": ("N m-1", "K = K^ EI / L^3 (a linear point spring; force K delta^n has "
                            "K = K^ EI d^(1-n) / L^3 in N m-n)"),
    "contact_damping": ("s m-1", "c = c^ T / d (Hunt-Crossley: force K delta^n (1 + c v))"),
    "impulse": ("N s", "P = P^ EI d T / L^3 (force times time)"),
    "energy": ("J", "E = E^ EI d^2 / L^3"),
}
"""Scale kind -> (SI units, how the dimensionless value is converted)."""

DIMENSIONLESS_NOTE = (
    "dimensionless model (seed paper Eq. 3-4): x in units of the beam length L, deflection w in "
    "units of the gap d to the stop, time in units of T = sqrt(rho A L^4 / EI) (so omega_1 = "
    "pi^2, frequencies in 1/T, velocities in d/T), modal coordinates eta_j in units of d "
    "(the shapes sqrt(2) sin(j pi x) are dimensionless), forces in EI d / L^3, impulses in "
    "EI d T / L^3, energy in EI d^2 / L^3; each variable's attribute scale names its kind; "
    "vibroimpact.to_si converts")
"""The sentence every dataset carries (attribute ``nondimensionalisation``)."""

PARAMETERS = {
    "beam.modes": Quantity("number of retained modes", "N", r"$N$"),
    "beam.damping": Quantity("modal damping ratio", "ζ", r"$\zeta$"),
    "obstacle.x": Quantity("stop position along the beam", "x_i", r"$x_i$", "length"),
    "obstacle.restitution": Quantity("coefficient of restitution", "R", r"$R$"),
    "obstacle.stiffness": Quantity("penalty stiffness", "K", r"$K$", "stiffness"),
    "obstacle.exponent": Quantity("penalty force exponent", "n", r"$n$"),
    "obstacle.contact_damping": Quantity("Hunt-Crossley contact damping", "c", r"$c$",
                                         "contact_damping"),
    "forcing.amplitude": Quantity("forcing amplitude", "F", r"$F$", "force"),
    "forcing.x": Quantity("forcing position along the beam", "x_f", r"$x_f$", "length"),
    "forcing.omega": Quantity("forcing frequency", "Ω", r"$\Omega$", "frequency"),
    "solver.t_end": Quantity("simulated time", "t_end", r"$t_{\mathrm{end}}$", "time"),
    "solver.dt": Quantity("time step", "Δt", r"$\Delta t$", "time"),
    "solver.rtol": Quantity("relative tolerance", "rtol", r"$\mathrm{rtol}$"),
    "solver.atol": Quantity("absolute tolerance", "atol", r"$\mathrm{atol}$"),
}
"""Scene fields with a physical meaning, by their dotted path."""


def parameter(path: str) -> Quantity:
    """The quantity of a scene field; an unlisted field is named by its path."""
    if path in PARAMETERS:
        return PARAMETERS[path]
    return Quantity(path, path, r"$\mathrm{" + path.replace("_", r"\_") + "}$")


def label(path: str) -> str:
    """An axis label, e.g. ``'forcing frequency $\\Omega$'``."""
    q = parameter(path)
    return q.long_name if q.long_name == path else f"{q.long_name} {q.tex}"
