"""Branch switching at a period doubling: the 2p-periodic orbit born where a p-orbit's
multiplier passes -1, and its branch.

At the period doubling (lambda*, x*) the p-orbit traversed twice solves the 2p shooting
system G2(u, lambda) = 0 (2m impacts: the p-orbit's sequence twice), and G2_u is singular
there: the p-map's multiplier -1 is the 2p-map's +1.  Its null vector phi (the smallest
right singular vector) is antisymmetric, the two halves' perturbations opposite, and the
doubled branch leaves the repeated p-branch along (phi, 0): a pitchfork of G2.  The first
point is corrected from z* + s (phi, 0) on the plane normal to (phi, 0), so the parameter is
free and lands on the side where the doubled orbit exists (lambda - lambda* ~ c s^2, on
either side); s starts at the spec's first step and is halved, with either sign, until the
corrected orbit's two halves differ (it is not the p-orbit twice).  The branch is then
followed away from the p-orbit and ends, besides the usual ends, where its two halves meet
again (``branch.DETAILS["rejoin"]``: the doubled orbit rejoins the p-branch at a period
doubling).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import xarray as xr

from ..engine import orbits
from ..engine.model import prepare
from ..scene import scene_from_dict
from .branch import MODE_SHAPING, Branch, Point, ShootingSystem, correct, make_point, trace
from .dataset import KIND, branch_dataset
from .spec import SWITCH_KINDS, ContinuationSpec, continuation_spec
MULTIPLIER_TOL = 1e-4
"""At the period doubling the p-orbit has a real multiplier within this of -1."""
SIMPLE = 1e-6
"""The 2p system's Jacobian must have one small singular value, below SIMPLE x the next
one: a simple period doubling."""
TRIES = 8
"""Halvings of the first step tried, each with either sign, before giving up."""
DISTINCT = 0.1
APART = 1e-8
"""The corrected orbit's halves must differ by at least DISTINCT x s x |phi's states| and
APART x (1 + |z|) (the p-orbit twice: they agree to rounding)."""


@dataclasses.dataclass(frozen=True)
class Doubling:
    """The period doubling switched at: the parameter, the p-orbit's phase-0 state, and which
    special point of which branch it is."""

    value: float
    eta: np.ndarray
    deta: np.ndarray
    index: int
    source: str


def switch_from(spec: ContinuationSpec, doubling: Doubling) -> tuple[ContinuationSpec, Branch]:
    """The doubled spec (period 2p, the state of its first point; the same [start, stop]: the
    doubled branch may turn back past the doubling) and its branch, followed away from the
    p-orbit."""
    system, z_star, phi = doubled_system(spec, doubling)
    first = first_point(system, z_star, phi, spec.step)
    doubled = dataclasses.replace(spec, period=2 * spec.period,
                                  state=(first.orbit.eta, first.orbit.deta))
    system.spec = doubled
    branch = trace(doubled, system, first)
    branch.impacts, branch.modes = system.m, system.model(doubling.value)[1].active.copy()
    return doubled, branch


def doubled_system(spec: ContinuationSpec, doubling: Doubling):
    """The 2p shooting system at the doubling, its unknowns z* (the p-orbit twice) and the
    null vector phi of its Jacobian in u."""
    where = f"special[{doubling.index}] of {doubling.source}"
    scene = spec.scene_at(doubling.value)
    orbit = orbits.periodic_orbit(scene, period=spec.period, guess=(doubling.eta, doubling.deta))
    m = orbit.impact_times.size
    if not orbit.converged or m == 0:
        raise ValueError(f"switch: {where}: no impacting period-{spec.period} orbit from its "
                         f"state at {spec.parameter} = {doubling.value:.10g}")
    gap = float(np.min(np.abs(orbit.multipliers + 1.0), initial=math.inf))
    if not gap <= MULTIPLIER_TOL:
        raise ValueError(f"switch: {where}: no multiplier of the period-{spec.period} orbit is "
                         f"-1 there (nearest at distance {gap:.3g}; allowed {MULTIPLIER_TOL:g})")
    reduce = (spec.parameter not in MODE_SHAPING
              and np.array_equal(orbit.modes, prepare(scene).active))
    twice = dataclasses.replace(spec, period=2 * spec.period)
    system = ShootingSystem(twice, 2 * m, reduce, doubled=True)
    u = orbits.shooting_unknowns(system.model(doubling.value)[1], scene, orbit)
    later = u.reshape(m, -1).copy()
    later[:, -1] += system.span(doubling.value) / 2.0
    z_star = np.concatenate([u, later.ravel(), [doubling.value]])
    _, jac = system.residual(z_star)
    _, sigma, vt = np.linalg.svd(jac[:, :-1])
    if not sigma[-1] <= SIMPLE * sigma[-2]:
        raise ValueError(f"switch: {where}: not a simple period doubling (singular values of "
                         f"the doubled shooting system {sigma[-1]:.3g}, {sigma[-2]:.3g} of "
                         f"{sigma[0]:.3g})")
    return system, z_star, np.append(vt[-1], 0.0)


def first_point(system: ShootingSystem, z_star, phi, step: float) -> Point:
    """The first point of the doubled branch: corrected from z* + s phi on the plane normal to
    phi, s = step halved until it converges to an orbit whose halves differ."""
    size = phi.size // system.m
    spread = float(np.max(np.abs(np.delete(phi[:-1], np.s_[size - 1::size]))))
    s = step
    for _ in range(TRIES):
        for sign in (1.0, -1.0):
            out = correct(system, z_star + sign * s * phi, phi)
            if out is None:
                continue
            z, its, jac = out
            apart = float(np.max(np.abs(system.halves(z))))
            if apart >= max(DISTINCT * s * spread, APART * (1.0 + np.max(np.abs(z)))):
                return make_point(system, z, jac, sign * phi, its, 0.0)
        s *= 0.5
    raise ValueError(f"switch: no doubled orbit found near {system.spec.parameter} = "
                     f"{z_star[-1]:.10g}: from every perturbation along the eigenvector of the "
                     "multiplier -1 the corrector failed or fell back onto the period-"
                     f"{system.spec.period // 2} orbit traversed twice")


def switch_branch(branch: xr.Dataset, special: int | None = None, *,
                  spec: ContinuationSpec | None = None) -> xr.Dataset:
    """The branch of doubled orbits born at period doubling ``special`` (an index on the
    branch Dataset's ``special`` dimension; default its first located period doubling), as a
    branch Dataset of period 2p with ``switched_from`` and ``switched_at`` attributes.
    ``spec``: the branch's ContinuationSpec (default: rebuilt from the Dataset's attributes)."""
    if branch.attrs.get("kind") != KIND:
        raise ValueError(f"switch: kind = {branch.attrs.get('kind', 'missing')!r}: a "
                         f"continuation branch Dataset is needed")
    k = _special_index(branch, special)
    spec = spec if spec is not None else spec_of_branch(branch)
    name = [c for c in branch.coords if c.startswith("special_") and not c.endswith("_ratio")][0]
    source = branch.attrs.get("continuation_file", "the branch")
    doubling = Doubling(value=float(branch[name].values[k]),
                        eta=branch.special_eta.values[k], deta=branch.special_eta_dot.values[k],
                        index=k, source=source)
    doubled, followed = switch_from(spec, doubling)
    ds = branch_dataset(doubled, followed)
    ds.attrs.update(switched_from=f"{source} (period {spec.period}): special[{k}], period_doubling "
                                  f"at {spec.parameter} = {doubling.value:.12g}",
                    switched_at=doubling.value)
    return ds


def _special_index(branch: xr.Dataset, special) -> int:
    """``special`` checked against the branch's located period doublings (default: the first)."""
    kinds = [str(v) for v in branch.special_kind.values]
    doublings = [i for i, kind in enumerate(kinds) if kind in SWITCH_KINDS]
    if special is None:
        if not doublings:
            raise ValueError(f"switch: no period_doubling located on the branch (its special "
                             f"points: {', '.join(kinds) or 'none'})")
        return doublings[0]
    if isinstance(special, bool) or not isinstance(special, (int, np.integer)) \
            or not 0 <= special < len(kinds):
        raise ValueError(f"special = {special!r}: must be the index of a special point of the "
                         f"branch (0 ... {len(kinds) - 1}; period doublings: "
                         f"{', '.join(map(str, doublings)) or 'none'})")
    if kinds[special] not in SWITCH_KINDS:
        raise ValueError(f"special = {special}: is a {kinds[special]}, not a period_doubling "
                         f"(period doublings: {', '.join(map(str, doublings)) or 'none'})")
    return int(special)


def spec_of_branch(branch: xr.Dataset) -> ContinuationSpec:
    """The ContinuationSpec a branch Dataset was followed with (its scene and settings)."""
    a = branch.attrs
    base = scene_from_dict(tomllib.loads(a["scene_toml"]))
    return continuation_spec(base, text=a.get("continuation_toml", ""),
                             source=a.get("continuation_file", "<continuation>"),
                             parameter=a["parameter"], start=float(a["start"]),
                             stop=float(a["stop"]), period=int(a["period"]),
                             step=float(a["step"]), max_points=int(a["max_points"]))
