"""Titles and axis labels from the physics: the base scene's values (dataset attributes, or the
``scene_toml`` of older files) written with the symbols of :mod:`vibroimpact.quantities`."""

from __future__ import annotations

import math

import numpy as np

from ..quantities import parameter

try:
    import tomllib
except ImportError:  # pragma: no cover - Python < 3.11
    import tomli as tomllib

OMEGA_1 = math.pi ** 2
FREQUENCY_LABEL = r"forcing frequency $\Omega/\omega_1$"
STROBE_LABEL = r"$w(x_i, t_n)$"
IMPACT_VELOCITY = r"$v^-$"
SCALE_UNITS = {
    "length": "$L$", "displacement": "$d$", "time": "$T$", "frequency": "$1/T$",
    "velocity": "$d/T$", "force": r"$EI\,d/L^3$", "stiffness": r"$EI/L^3$",
    "contact_damping": "$T/d$", "impulse": r"$EI\,d\,T/L^3$", "energy": r"$EI\,d^2/L^3$",
}
"""The unit of each scale kind of :mod:`vibroimpact.quantities` in the dimensionless model
(mathtext): a force F = 72 means 72 EI d / L^3."""
SCENE_FIELDS = ("obstacle.law", "obstacle.restitution", "obstacle.stiffness", "obstacle.exponent",
                "obstacle.contact_damping", "forcing.amplitude", "forcing.omega", "forcing.x",
                "beam.damping", "beam.modes", "obstacle.x", "solver.t_end")


def scene_values(ds) -> dict:
    """The base scene's values by dotted path: the attributes ``beam_modes``, ... where present,
    else the dataset's ``scene_toml``; fields found in neither are absent."""
    values = {}
    try:
        tables = tomllib.loads(str(ds.attrs.get("scene_toml", "")))
    except tomllib.TOMLDecodeError:          # a title is not worth failing over
        tables = {}
    for section, table in tables.items():
        if isinstance(table, dict):
            values.update({f"{section}.{key}": v for key, v in table.items()})
    for path in SCENE_FIELDS:
        attr = path.replace(".", "_")
        if attr in ds.attrs:
            v = ds.attrs[attr]
            values[path] = v.item() if isinstance(v, np.generic) else v
    return {p: values[p] for p in SCENE_FIELDS if p in values}


def _number(v) -> str:
    return f"{v:.4g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _term(path, value, tex) -> str:
    q = parameter(path)
    return f"{q.tex if tex else q.symbol} = {_number(value)}"


def scene_title(values: dict, omit=(), tex=True) -> str:
    """'impulse law, R = 0.8, F = 72, Ω/ω₁ = 1, ζ = 0.02, N = 4, x_i = 0.5' (mathtext if
    ``tex``), leaving out the fields in ``omit`` (the swept ones) and what the law ignores."""
    v = {p: x for p, x in values.items() if p not in omit}
    parts = []
    law = values.get("obstacle.law")
    if "obstacle.law" in v:
        parts.append(f"{law} law")
    if law in (None, "impulse", "collocation") and "obstacle.restitution" in v:
        parts.append(_term("obstacle.restitution", v["obstacle.restitution"], tex))
    if law == "penalty":
        if "obstacle.stiffness" in v:
            parts.append(f"{parameter('obstacle.stiffness').tex if tex else 'K'} = "
                         f"{v['obstacle.stiffness']:.3g}")
        for path, neutral in (("obstacle.exponent", 1.0), ("obstacle.contact_damping", 0.0)):
            if path in v and v[path] != neutral:
                parts.append(_term(path, v[path], tex))
    amplitude = values.get("forcing.amplitude")
    if amplitude == 0:
        if "forcing.amplitude" in v:
            parts.append("free vibration")
    else:
        if "forcing.amplitude" in v:
            parts.append(_term("forcing.amplitude", v["forcing.amplitude"], tex))
        if "forcing.omega" in v:
            ratio = r"$\Omega/\omega_1$" if tex else "Ω/ω₁"
            parts.append(f"{ratio} = {v['forcing.omega'] / OMEGA_1:.4g}")
        if "forcing.x" in v and v["forcing.x"] != values.get("obstacle.x"):
            parts.append(_term("forcing.x", v["forcing.x"], tex))
    for path in ("beam.damping", "beam.modes", "obstacle.x"):
        if path in v:
            parts.append(_term(path, v[path], tex))
    return ", ".join(parts)


def axis_values(ds, dim: str, path: str):
    """(values, label, integer) of a swept coordinate: the forcing frequency as Ω/ω₁ (the
    ``omega_ratio`` coordinate where the file has it), any other field by its symbol, string
    values (a law, a method) at positions 0, 1, ...."""
    x = np.asarray(ds[dim].values)
    if x.dtype.kind not in "iuf":
        return np.arange(x.size, dtype=float), f"{parameter(path).long_name}: " + \
            ", ".join(map(str, x)), True
    if path == "forcing.omega":
        if "omega_ratio" in ds.coords and ds["omega_ratio"].dims == (dim,):
            return np.asarray(ds["omega_ratio"].values, dtype=float), FREQUENCY_LABEL, False
        return x / OMEGA_1, FREQUENCY_LABEL, False
    q = parameter(path)
    text = q.long_name if q.long_name == path else f"{q.long_name} {q.tex}"
    return x.astype(float), text, x.dtype.kind in "iu"


def with_unit(label: str, path: str) -> str:
    """An axis label with the model unit of the field: 'forcing amplitude $F$ [$EI\\,d/L^3$]';
    dimensionless fields and the frequency ratio Ω/ω₁ unchanged."""
    unit = SCALE_UNITS.get(parameter(path).scale)
    if unit is None or path == "forcing.omega":
        return label
    return f"{label} [{unit}]"
