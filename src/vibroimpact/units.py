"""Dimensionless datasets to SI units (:func:`to_si`).

Every variable that has a physical meaning carries the attribute ``scale``, a key of
:data:`vibroimpact.quantities.SCALES`, written when its dataset is built; this module only
knows the factor of each kind.  Variables without ``scale`` (counts, ratios, relative errors,
flags, strings, wall-clock times already in seconds) are left as they are.
"""

from __future__ import annotations

import math

import xarray as xr

from .quantities import SCALES

__all__ = ["to_si", "si_factors"]


def si_factors(length: float, bending_stiffness: float, mass_per_length: float,
               gap: float) -> dict[str, float]:
    """Scale kind -> the factor that turns the dimensionless value into SI.

    With T = sqrt(rho A L^4 / EI): x = L x^, w = d w^, t = T t^ (quantities module docstring).
    """
    L, EI, rho_a, d = (_positive(name, value) for name, value in (
        ("length", length), ("bending_stiffness", bending_stiffness),
        ("mass_per_length", mass_per_length), ("gap", gap)))
    T = math.sqrt(rho_a * L**4 / EI)
    force = EI * d / L**3
    factors = {
        "none": 1.0,
        "length": L,
        "displacement": d,
        "time": T,
        "frequency": 1.0 / T,
        "velocity": d / T,
        "force": force,
        "stiffness": EI / L**3,
        "contact_damping": T / d,
        "impulse": force * T,
        "energy": EI * d**2 / L**3,
    }
    return factors


def to_si(ds: xr.Dataset, length: float, bending_stiffness: float, mass_per_length: float,
          gap: float) -> xr.Dataset:
    """A copy of a dataset written by the package with every scaled variable in SI units.

    ``length`` L (m), ``bending_stiffness`` EI (N m2), ``mass_per_length`` rho A (kg m-1),
    ``gap`` d (m) between the beam at rest and the stop.  Each variable (coordinates too)
    whose ``scale`` attribute names a kind is multiplied by that kind's factor and gets its
    SI ``units``; the attribute ``si_conversion`` records L, EI, rho A and d.  The scene's
    attributes (``forcing_omega``, ``scene_toml``, ...) stay dimensionless: they are the
    model's input.  A dataset converted already is refused.
    """
    factors = si_factors(length, bending_stiffness, mass_per_length, gap)
    if "si_conversion" in ds.attrs:
        raise ValueError("to_si: the dataset is in SI units already (attribute si_conversion)")
    if not any("scale" in var.attrs for var in ds.variables.values()):
        raise ValueError("to_si: no variable has a scale attribute (not a dataset written by "
                         "this version of vibroimpact); nothing to convert")
    out = ds.copy()
    for name, var in ds.variables.items():
        kind = var.attrs.get("scale")
        if kind is None or kind == "none":
            continue
        if kind not in SCALES:
            raise ValueError(f"to_si: variable {name} has scale {kind!r}; known scales: "
                             f"{', '.join(SCALES)}")
        converted = var.copy(data=var.values * factors[kind])
        converted.attrs["units"] = SCALES[kind][0]
        out[name] = converted
    out.attrs["si_conversion"] = (
        f"converted to SI by vibroimpact.to_si with L = {factors['length']:.17g} m, EI = "
        f"{float(bending_stiffness):.17g} N m2, rho A = {float(mass_per_length):.17g} kg m-1, "
        f"d = {factors['displacement']:.17g} m (T = sqrt(rho A L^4 / EI) = "
        f"{factors['time']:.17g} s); each variable's scale attribute names its conversion; "
        "the scene attributes stay dimensionless")
    out.attrs["si_length"] = factors["length"]
    out.attrs["si_bending_stiffness"] = float(bending_stiffness)
    out.attrs["si_mass_per_length"] = float(mass_per_length)
    out.attrs["si_gap"] = factors["displacement"]
    return out


def _positive(name: str, value) -> float:
    if isinstance(value, bool):
        raise ValueError(f"to_si: {name} = {value!r} is not a number (give a finite value > 0 "
                         "in SI units)")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"to_si: {name} = {value!r} is not a number (give a finite value "
                         "> 0 in SI units)") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"to_si: {name} = {value!r} must be a finite number > 0 (SI units)")
    return v
