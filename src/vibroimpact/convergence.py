"""Modal convergence: how many modes does a scene need?

:func:`run_convergence` simulates a scene (``solver.method = "exact"``) once for each number
of modes N in a list, compares each N with the next one and suggests the smallest N from which
every later comparison agrees within a tolerance.  For each N it records

- the number of impacts in [0, t_end] and the first k of them, k = the smallest impact count
  over all N (impacts are matched by order): ``impact_time``, ``velocity_before`` (the impact
  velocity at x_i), ``energy_loss`` (= energy_before - energy_after) and ``impulse``;
- the stroboscopic state: w and w_t at x_i at t = m 2 pi/Omega, m = 1 .. floor(t_end Omega/2 pi),
  in a forced scene; in an unforced one (or when t_end is shorter than one period) the state
  at t_end;
- U(N) = sum_j phi_j(x_i)^2 (the impulse law's unit velocity; 2 per odd mode at x_i = 0.5);
- in a forced scene whose stroboscopic modal state repeats (period p <= MAX_ORBIT_PERIOD
  forcing periods over the last samples, relative tolerance ORBIT_TOL): the Floquet
  multipliers of that orbit, refined by shooting from the last sample (``periodic_orbit``;
  impulse and collocation laws) -- ``orbit_period``, ``multiplier_abs``/``multiplier_arg``
  (over the simulated modes, largest first, NaN-padded), ``max_multiplier``, and
  ``multiplier_status`` saying why they are missing where they are.  Reported, not part of the
  agreement criterion: with the impulse law the orbit (its impact sequence) may itself change
  with N, and so its multipliers (``change_max_multiplier``).

Changes from N to the next N of the list that simulates more modes (``compared_with``;
N = 2k - 1 and 2k are the same model at x_i = x_f = 0.5, so both are compared with 2k + 1),
stored at N (NaN where no larger model is in the range):

- ``change_impact_time``: max_k |t_k(N') - t_k(N)| (absolute, dimensionless time; the first
  mode's period is 2/pi);
- ``change_velocity``: max_k |v_k(N') - v_k(N)| / max_k max(|v_k(N)|, |v_k(N')|);
- ``change_energy_loss``: max_k |dE_k(N') - dE_k(N)| / max(max_k |dE_k|, 1e-9 max_k E_before)
  (the floor keeps R = 1, where dE is rounding noise, from dividing 0 by 0);
- ``change_strobe``: max over samples of |dw| and |dw_t|/omega_1 (omega_1 = pi^2: velocity
  in displacement units), relative to max(1, the largest |w|, |w_t|/omega_1) (1 = the gap);
- ``change_impacts``: |impacts(N') - impacts(N)|.

A comparison N -> N' agrees when both runs ended ``ok``, the impact counts are equal and the
four changes are <= ``tol``.  ``suggested_modes`` is the smallest N from which every later
comparison agrees; it needs a larger model to confirm it, so the largest model of the range
is never suggested.  -1 with ``converged = 0`` when the last comparison does not agree.

The physics this shows with the impulse law: U grows with N (2 per odd mode at x_i = 0.5),
so the impulse of an impact, (1 + R) v/U, and its energy loss, (1 - R^2) v^2/(2 U), shrink as
modes are added and the beam bounces off in several smaller impacts instead -- point-impact
sequences need not converge in N at all, and the table says so.  Modes that neither the stop
nor the force nor the initial state can excite (even modes at x_i = x_f = 0.5) are dropped by
the engine, so N = 2k and 2k - 1 give identical results there.
"""

from __future__ import annotations

import math
import re

import numpy as np
import xarray as xr

from . import modal
from .engine import simulate
from .engine.orbits import periodic_orbit
from .engine.dataset import file_attributes, scene_attributes
from .io import DIMENSIONLESS, cf_flags, cf_label, write_netcdf
from .io import cf_variable as var
from .parallel import one_thread
from .scene import MAX_MODES, Scene, with_value
from .sweep.points import classify_orbit

__all__ = ["parse_modes", "convergence_scenes", "run_convergence", "suggest_modes",
           "convergence_table", "write_convergence", "ENERGY_FLOOR"]

ENERGY_FLOOR = 1e-9
"""Energy-loss changes are relative to max(largest loss, ENERGY_FLOOR * largest energy)."""
OMEGA_1 = math.pi ** 2
CHANGES = ("change_impact_time", "change_velocity", "change_energy_loss", "change_strobe")
MAX_LIST = 2_000
COMPARED = ("impact_time", "velocity_before", "energy_before", "energy_after", "impulse")
"""The impact variables compared between N, in the columns of each N's ``impacts`` array."""
TIME, VELOCITY, ENERGY_BEFORE, ENERGY_AFTER, IMPULSE = range(len(COMPARED))
AGREEMENT = {-1: "not_compared", 0: "disagrees", 1: "agrees"}
MAX_ORBIT_PERIOD = 8
ORBIT_TOL = 1e-6
"""A forced run's orbit: the smallest p <= MAX_ORBIT_PERIOD after which the stroboscopic
modal state repeats within ORBIT_TOL (relative, energy norm; sweep.points.classify_orbit)."""


# --------------------------------------------------------------------------- arguments


def parse_modes(text) -> tuple[int, ...]:
    """``"1..32"`` (inclusive range), ``"1,2,4,8"`` (list) or an int/sequence -> sorted tuple.

    At least two distinct values in 1..MAX_MODES; ``ValueError`` (naming ``--modes``) otherwise.
    """
    if isinstance(text, (list, tuple, range, np.ndarray)):
        values = [_mode_value(v, text) for v in text]
    else:
        s = str(text).strip()
        m = re.fullmatch(r"\s*(\S+?)\s*\.\.\s*(\S+)\s*", s)
        if m:
            a, b = (_mode_value(v, s) for v in m.groups())
            if b <= a:
                raise ValueError(f"--modes {s}: the range end {b} must be greater than its start {a}")
            values = list(range(a, b + 1))
        else:
            parts = [p.strip() for p in s.split(",")]
            if any(not p for p in parts):
                raise ValueError(f"--modes {s}: expected a range like 1..32 or a list like 1,2,4,8")
            values = [_mode_value(p, s) for p in parts]
    if len(values) > MAX_LIST:
        raise ValueError(f"--modes: at most {MAX_LIST} values")
    if len(set(values)) != len(values):
        dup = sorted({v for v in values if values.count(v) > 1})
        raise ValueError(f"--modes {text}: {dup[0]} is given twice (values must be distinct)")
    if len(values) < 2:
        raise ValueError(f"--modes {text}: give at least two numbers of modes to compare")
    return tuple(sorted(values))


def _mode_value(v, whole) -> int:
    if isinstance(v, (bool, np.bool_)):
        raise ValueError(f"--modes {whole}: {v!r} is not an integer")
    if isinstance(v, (int, np.integer)):
        n = int(v)
    else:
        try:
            n = int(str(v).strip())
        except ValueError:
            raise ValueError(f"--modes {whole}: {str(v).strip()!r} is not an integer (expected a "
                             "range like 1..32 or a list like 1,2,4,8)") from None
    if not 1 <= n <= MAX_MODES:
        raise ValueError(f"--modes {whole}: {n} is out of range (numbers of modes are 1..{MAX_MODES})")
    return n


def validate_tol(tol) -> float:
    """A finite tolerance > 0."""
    try:
        value = float(tol)
    except (TypeError, ValueError):
        raise ValueError(f"--tol {tol!r}: must be a number > 0") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"--tol {tol!r}: must be a finite number > 0")
    return value


def convergence_scenes(scene: Scene, modes, t_end: float | None = None) -> list[Scene]:
    """One validated scene per N (method exact, t_end overridden); errors name N."""
    scene = _study_scene(scene, t_end)
    out = []
    for n in modes:
        try:
            s = with_value(scene, "beam.modes", int(n))
            s = with_value(s, "output.sample_dt", _strobe_dt(s))
        except ValueError as err:
            raise ValueError(f"--modes: with beam.modes = {n}: {err}") from None
        out.append(s)
    return out


def _study_scene(scene: Scene, t_end: float | None) -> Scene:
    """The scene every N derives from: method exact, t_end overridden."""
    if t_end is not None:
        scene = with_value(scene, "solver.t_end", t_end)
    if scene.solver.method != "exact":
        scene = with_value(scene, "solver.method", "exact")
    return scene


def _forced(scene: Scene) -> bool:
    return scene.forcing.amplitude != 0.0 and scene.forcing.omega > 0.0


def _strobe_dt(scene: Scene):
    """Sampling step of the stroboscopic state: the forcing period if at least one fits."""
    if not _forced(scene):
        return None
    period = 2.0 * math.pi / scene.forcing.omega
    return period if period <= scene.solver.t_end * (1.0 + 1e-12) else None


# --------------------------------------------------------------------------- one N


def _one(scene: Scene) -> dict:
    """Simulate one N; only plain arrays come back (cheap to send between processes)."""
    try:
        with one_thread():
            ds = simulate(scene)
    except Exception as exc:  # one bad N never stops the study
        return dict(status="error", message=f"{type(exc).__name__}: {exc}", impacts=np.zeros((0, len(COMPARED))),
                    strobe=np.zeros((0, 3)), unit_velocity=math.nan, simulated=0, t_reached=math.nan,
                    orbit_period=0, multipliers=np.zeros(0, dtype=complex),
                    multiplier_status="the run raised")
    a = ds.attrs
    imp = np.stack([ds[v].values for v in COMPARED], axis=1)
    if "t" in ds.dims:
        t = ds["t"].values
        strobe = np.stack([t, ds["w"].values, ds["w_dot"].values], axis=1)[1:]
    else:
        phi = modal.mode_shapes(scene.obstacle.x, scene.beam.modes)
        ok = a["status"] == "ok"
        w = float(phi @ ds["eta_final"].values) if ok else math.nan
        v = float(phi @ ds["eta_dot_final"].values) if ok else math.nan
        strobe = np.array([[float(a["t_reached"]), w, v]])
    period, mu, why = _orbit_multipliers(scene, ds)
    return dict(status=str(a["status"]), message=str(a.get("status_message", "")) if a["status"] != "ok" else "",
                impacts=imp, strobe=strobe, unit_velocity=float(a["unit_velocity"]),
                simulated=int(np.sum(ds["mode_simulated"].values)), t_reached=float(a["t_reached"]),
                orbit_period=period, multipliers=mu, multiplier_status=why)


def _orbit_multipliers(scene: Scene, ds: xr.Dataset):
    """(p, multipliers, "" or why there are none) of the orbit a forced run settled on."""
    none = np.zeros(0, dtype=complex)
    if "t" not in ds.dims or not _forced(scene):
        return 0, none, "not a periodic scene (no forcing, or t_end shorter than a period)"
    if ds.attrs["status"] != "ok":
        return 0, none, "the run ended early"
    states = np.concatenate([ds["eta"].values, ds["eta_dot"].values], axis=1)[1:]
    period = classify_orbit(states[-4 * MAX_ORBIT_PERIOD:], modal.frequencies(scene.beam.modes),
                            MAX_ORBIT_PERIOD, ORBIT_TOL)
    if period == 0:
        return 0, none, (f"no period <= {MAX_ORBIT_PERIOD} in the stroboscopic samples (not "
                         f"settled within t_end, or not periodic)")
    if scene.obstacle.law == "penalty":
        return period, none, "penalty law: periodic orbits are shot for impulse and collocation"
    n = scene.beam.modes
    orbit = periodic_orbit(scene, period=period, guess=(states[-1, :n], states[-1, n:]))
    if not orbit.converged:
        return period, none, "shooting from the last sample did not converge"
    return period, orbit.multipliers, ""


def _run_all(scenes, jobs: int):
    if jobs == 1 or len(scenes) == 1:
        return [_one(s) for s in scenes]
    # the smallest N here first: it compiles the kernel (once, with its notice) before the
    # workers load it; then the largest N first (most expensive), results put back in order
    order = sorted(range(len(scenes)), key=lambda i: -scenes[i].beam.modes)
    out = [None] * len(scenes)
    out[order[-1]] = _one(scenes[order[-1]])
    import joblib      # only for jobs > 1: keeps ``import vibroimpact`` light

    with joblib.parallel_config(backend="loky", inner_max_num_threads=1):
        results = joblib.Parallel(n_jobs=jobs, batch_size=1)(
            joblib.delayed(_one)(scenes[i]) for i in order[:-1])
    for i, r in zip(order[:-1], results):
        out[i] = r
    return out


# --------------------------------------------------------------------------- comparison


def _max_abs(a):
    return float(np.max(np.abs(a))) if a.size else 0.0


def _pair_changes(r0: dict, r1: dict, k: int) -> dict:
    """Changes from one N (r0) to the next (r1) over the first k impacts and the strobe."""
    i0, i1 = r0["impacts"][:k], r1["impacts"][:k]
    out = {}
    out["change_impact_time"] = _max_abs(i1[:, TIME] - i0[:, TIME])
    vs = max(_max_abs(i0[:, VELOCITY]), _max_abs(i1[:, VELOCITY]))
    out["change_velocity"] = _max_abs(i1[:, VELOCITY] - i0[:, VELOCITY]) / vs if vs > 0 else 0.0
    l0 = i0[:, ENERGY_BEFORE] - i0[:, ENERGY_AFTER]
    l1 = i1[:, ENERGY_BEFORE] - i1[:, ENERGY_AFTER]
    es = max(_max_abs(l0), _max_abs(l1),
             ENERGY_FLOOR * max(_max_abs(i0[:, ENERGY_BEFORE]), _max_abs(i1[:, ENERGY_BEFORE])))
    out["change_energy_loss"] = _max_abs(l1 - l0) / es if es > 0 else 0.0
    s0, s1 = r0["strobe"], r1["strobe"]
    m = min(s0.shape[0], s1.shape[0])
    if m == 0 or s0.shape[0] != s1.shape[0]:
        out["change_strobe"] = math.nan
    else:
        a = np.concatenate([s0[:, 1], s0[:, 2] / OMEGA_1])
        b = np.concatenate([s1[:, 1], s1[:, 2] / OMEGA_1])
        scale = max(1.0, _max_abs(a), _max_abs(b))
        out["change_strobe"] = _max_abs(b - a) / scale if np.all(np.isfinite(a) & np.isfinite(b)) else math.nan
    out["change_impacts"] = abs(r1["impacts"].shape[0] - r0["impacts"].shape[0])
    return out


def _agrees(changes: dict, ok: bool, tol: float) -> bool:
    if not ok or changes["change_impacts"] != 0:
        return False
    return all(math.isfinite(changes[c]) and changes[c] <= tol for c in CHANGES)


def next_distinct(keys) -> np.ndarray:
    """Index of the next entry whose key differs (-1: none); keys are per-N model signatures."""
    keys = list(keys)
    out = np.full(len(keys), -1, dtype=np.int64)
    for i in range(len(keys)):
        for j in range(i + 1, len(keys)):
            if keys[j] != keys[i]:
                out[i] = j
                break
    return out


def suggest_modes(modes, agree) -> int:
    """Smallest N from which every later comparison agrees; -1 if the last one does not.

    ``agree[i]`` is True/False for modes[i] compared with its next distinct N, or None where
    there is no later distinct N (the last group, which therefore cannot be suggested: no
    larger model confirms it).
    """
    agree = list(agree)
    compared = [i for i, a in enumerate(agree) if a is not None]
    if not compared or not agree[compared[-1]]:
        return -1
    i = compared[-1]
    while i > 0 and agree[i - 1]:
        i -= 1
    return int(modes[i])


def run_convergence(scene: Scene, modes, *, tol: float = 1e-3, t_end: float | None = None,
                    jobs: int = 1) -> xr.Dataset:
    """Simulate ``scene`` for every N in ``modes`` and return the convergence Dataset.

    ``modes``: a string ``"1..32"`` / ``"1,2,4,8"`` or a sequence of ints.  Arguments are
    validated (and every N's scene built) before any simulation runs.  Dimensions ``modes``
    and ``impact``; attributes ``suggested_modes`` (-1 if not converged) and ``converged``
    (0/1).  See the module docstring for the definitions.
    """
    modes = parse_modes(modes)
    tol = validate_tol(tol)
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"--jobs {jobs!r}: must be an integer >= 1")
    scenes = convergence_scenes(scene, modes, t_end)
    results = _run_all(scenes, jobs)
    return _dataset(_study_scene(scene, t_end), modes, tol, results)


def _dataset(scene: Scene, modes, tol: float, results) -> xr.Dataset:
    nm = len(modes)
    counts = np.array([r["impacts"].shape[0] for r in results], dtype=np.int64)
    ok = np.array([r["status"] == "ok" for r in results])
    ran = [c for c, r in zip(counts, results) if r["status"] != "error"]
    k = int(min(ran)) if ran else 0
    imp = np.full((nm, k, len(COMPARED)), np.nan)
    for i, r in enumerate(results):
        if r["status"] != "error":
            imp[i] = r["impacts"][:k]
    changes = {c: np.full(nm, np.nan) for c in CHANGES}
    change_impacts = np.full(nm, -1, dtype=np.int64)
    agree = np.full(nm, -1, dtype=np.int8)
    # runs with the same simulated modes are the same model (e.g. N = 2k - 1 and 2k at
    # x_i = x_f = 0.5): each N is compared with the next N that simulates more modes
    keys = [("error", i) if r["status"] == "error" else r["simulated"] for i, r in enumerate(results)]
    nxt = next_distinct(keys)
    for i in range(nm):
        j = int(nxt[i])
        if j < 0:
            continue                      # no larger model in the range: unconfirmed
        if "error" in (results[i]["status"], results[j]["status"]):
            agree[i] = 0                  # nothing to compare: NaN changes, no agreement
            continue
        ch = _pair_changes(results[i], results[j], k)
        for c in CHANGES:
            changes[c][i] = ch[c]
        change_impacts[i] = ch["change_impacts"]
        agree[i] = _agrees(ch, bool(ok[i] and ok[j]), tol)
    suggested = suggest_modes(modes, [None if a < 0 else bool(a) for a in agree])
    compared_with = np.where(nxt >= 0, np.array(modes)[np.maximum(nxt, 0)], -1)
    ns = max(r["strobe"].shape[0] for r in results)
    strobe = np.full((nm, ns, 3), np.nan)
    for i, r in enumerate(results):
        strobe[i, : r["strobe"].shape[0]] = r["strobe"]
    loss = imp[:, :, ENERGY_BEFORE] - imp[:, :, ENERGY_AFTER]
    forced = _forced(scene)
    mean_loss = loss.mean(axis=1) if k else np.full(nm, np.nan)

    nmu = max([r["multipliers"].size for r in results] + [1])
    mu = np.full((nm, nmu), np.nan + 0j)
    for i, r in enumerate(results):
        mu[i, : r["multipliers"].size] = r["multipliers"]
    top = np.abs(mu[:, 0])
    change_top = np.where(nxt >= 0, np.abs(top[np.maximum(nxt, 0)] - top), np.nan)

    mi = ("modes", "impact")
    data = {
        "impacts": var(("modes",), counts, "impacts in [0, t_end]"),
        "unit_velocity": var(("modes",), np.array([r["unit_velocity"] for r in results]),
                             "U = sum_j phi_j(x_i)^2 over the N modes"),
        "modes_simulated": var(("modes",), np.array([r["simulated"] for r in results], dtype=np.int64),
                               "modes actually simulated (the others cannot be excited)"),
        "status": cf_label(("modes",), [r["status"] for r in results], "simulation status"),
        "message": cf_label(("modes",), [r["message"] for r in results], "status message or error"),
        "t_reached": var(("modes",), np.array([r["t_reached"] for r in results]), "time reached",
                         scale="time"),
        "impact_time": var(mi, imp[:, :, TIME], "time of impact k (impacts matched by order)",
                           scale="time"),
        "velocity_before": var(mi, imp[:, :, VELOCITY], "impact velocity at x_i (just before impact k)",
                               scale="velocity"),
        "energy_loss": var(mi, loss, "energy lost at impact k (energy_before - energy_after)",
                           scale="energy"),
        "impulse": var(mi, imp[:, :, IMPULSE], "impulse of impact k", scale="impulse"),
        "energy_loss_mean": var(("modes",), mean_loss,
                                "mean energy loss per impact over the compared impacts",
                                scale="energy"),
        "strobe_time": var(("modes", "strobe"), strobe[:, :, 0],
                           "time of the stroboscopic sample" if forced else "time of the final state",
                           scale="time"),
        "strobe_w": var(("modes", "strobe"), strobe[:, :, 1], "displacement w at x_i at the sample",
                        scale="displacement"),
        "strobe_v": var(("modes", "strobe"), strobe[:, :, 2], "velocity w_t at x_i at the sample",
                        scale="velocity"),
        "change_impact_time": var(("modes",), changes["change_impact_time"],
                                  "max |impact time change| from this N to the next",
                                  scale="time", comment="absolute; NaN at the last N"),
        "change_velocity": var(("modes",), changes["change_velocity"],
                               "max |impact velocity change| to the next N, relative to the largest",
                               comment="NaN at the last N"),
        "change_energy_loss": var(("modes",), changes["change_energy_loss"],
                                  "max |energy loss per impact change| to the next N, relative",
                                  comment=f"relative to max(largest loss, {ENERGY_FLOOR:g} x largest "
                                          "energy before impact); NaN at the last N"),
        "change_strobe": var(("modes",), changes["change_strobe"],
                             "max |strobe state change| (w, w_t/pi^2) to the next N, relative to "
                             "max(1, largest)", comment="NaN at the last N or if a run stopped early"),
        "change_impacts": var(("modes",), change_impacts,
                              "|change in the number of impacts| to the next N", comment="-1 at the last N"),
        "compared_with": var(("modes",), compared_with.astype(np.int64),
                             "the next N that simulates more modes (what the changes compare with)",
                             comment="-1: no larger model in the range"),
        "orbit_period": var(("modes",), np.array([r["orbit_period"] for r in results],
                                                 dtype=np.int64),
                            "period of the orbit the run settled on, in forcing periods",
                            comment=f"0: none <= {MAX_ORBIT_PERIOD} found (see multiplier_status)"),
        "multiplier_abs": var(("modes", "multiplier"), np.abs(mu),
                              "modulus of the orbit's Floquet multiplier (simulated modes)",
                              comment="NaN: no orbit, or fewer simulated modes"),
        "multiplier_arg": var(("modes", "multiplier"), np.angle(mu),
                              "argument of the orbit's Floquet multiplier", "rad"),
        "max_multiplier": var(("modes",), top, "largest modulus of the orbit's multipliers"),
        "change_max_multiplier": var(("modes",), change_top,
                                     "|change of max_multiplier| from this N to compared_with",
                                     comment="reported, not part of the agreement criterion"),
        "multiplier_status": cf_label(("modes",), [r["multiplier_status"] for r in results],
                                      "why the multipliers are missing (\"\" where they are given)"),
        "agrees_with_next": cf_flags(("modes",), agree,
                                     "whether this N and compared_with agree within tol", AGREEMENT,
                                     comment="agrees: both ok, same impact count, every change "
                                             "<= tol; not_compared: no larger model to compare with"),
    }
    coords = {
        "modes": ("modes", np.array(modes, dtype=np.int64),
                  {"long_name": "number of retained modes", "units": DIMENSIONLESS,
                   "scene_path": "beam.modes"}),
        "impact": ("impact", np.arange(1, k + 1), {"long_name": "impact number (matched by order)",
                                                   "units": DIMENSIONLESS}),
        "multiplier": ("multiplier", np.arange(nmu), {
            "long_name": "rank of the Floquet multiplier by modulus (0: largest)",
            "units": DIMENSIONLESS}),
        "strobe": ("strobe", np.arange(1, ns + 1),
                   {"long_name": ("stroboscopic sample m, t = m 2 pi / Omega" if forced
                                  else "final state"), "units": DIMENSIONLESS}),
    }
    attrs = file_attributes("vibroimpact modal convergence",
                            f"convergence over modes {_modes_text(modes)}")
    attrs.update(scene_attributes(scene, leave_out=("beam.modes", "output.sample_dt")))
    attrs.update(
        kind="convergence", modes_tested=_modes_text(modes), tol=tol,
        t_end=float(scene.solver.t_end), method="exact", forced=int(forced),
        compared_impacts=k, suggested_modes=int(suggested), converged=int(suggested > 0),
        criterion=("each N is compared with the next N that simulates more modes (compared_with); "
                   "they agree when both runs are ok, their impact counts are equal and "
                   "change_impact_time, change_velocity, change_energy_loss and change_strobe are all "
                   "<= tol; suggested_modes is the smallest N from which every later comparison "
                   "agrees (-1: not converged within the range; the largest model cannot be "
                   "suggested, nothing confirms it)"),
        strobe_note=("w and w_t at x_i at t = m 2 pi/Omega, m = 1, 2, ... (forced scene)"
                     if forced and ns and _strobe_dt(scene) is not None
                     else "w and w_t at x_i at t_end (unforced scene, or t_end < one forcing period)"),
    )
    return xr.Dataset(data, coords=coords, attrs=attrs)


# --------------------------------------------------------------------------- output


def _fmt(v, spec=".3g"):
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return "-" if not math.isfinite(v) else format(float(v), spec)


def _modes_text(modes) -> str:
    """``1..32`` for a contiguous range, else the comma list."""
    modes = list(modes)
    if len(modes) > 2 and modes == list(range(modes[0], modes[-1] + 1)):
        return f"{modes[0]}..{modes[-1]}"
    return ",".join(map(str, modes))


def convergence_table(ds: xr.Dataset) -> str:
    """The printed table and a plain verdict line."""
    head = (f"{'N':>5} {'sim':>4} {'U':>7} {'impacts':>8} {'status':>8} {'vs N':>5} "
            f"{'d t_impact':>10} {'d v':>9} {'d E_loss':>9} {'d strobe':>9} {'d count':>7}  agree"
            + ("  p  |mu|max" if "max_multiplier" in ds else ""))
    lines = [head]
    for i, n in enumerate(ds["modes"].values):
        j = int(ds["compared_with"].values[i])
        dc = int(ds["change_impacts"].values[i])
        ag = int(ds["agrees_with_next"].values[i])
        lines.append(
            f"{int(n):>5} {int(ds['modes_simulated'].values[i]):>4} "
            f"{_fmt(ds['unit_velocity'].values[i], '.4g'):>7} "
            f"{int(ds['impacts'].values[i]):>8} {str(ds['status'].values[i]):>8} "
            f"{'-' if j < 0 else str(j):>5} "
            f"{_fmt(ds['change_impact_time'].values[i]):>10} {_fmt(ds['change_velocity'].values[i]):>9} "
            f"{_fmt(ds['change_energy_loss'].values[i]):>9} {_fmt(ds['change_strobe'].values[i]):>9} "
            f"{'-' if dc < 0 else str(dc):>7}  {'-' if ag < 0 else ('yes' if ag else 'no'):<5}"
            + (_orbit_cells(ds, i) if "max_multiplier" in ds else ""))
    a = ds.attrs
    if "max_multiplier" in ds and np.any(ds["orbit_period"].values > 0):
        lines.append("p, |mu|max: the period (forcing periods) of the orbit each N settled on and "
                     "the largest modulus of its Floquet multipliers (reported, not compared: "
                     "with the impulse law the orbit may change with N)")
    lines.append(f"sim: modes simulated (unexcitable ones dropped); changes are from N to 'vs N', the "
                 f"next N that simulates more modes; {a['compared_impacts']} impacts compared (the "
                 f"fewest over all N); tol {a['tol']:g}")
    for i in np.flatnonzero(np.asarray(ds["message"].values, dtype=str) != ""):
        lines.append(f"N = {int(ds['modes'].values[i])}: {ds['status'].values[i]}: {ds['message'].values[i]}")
    if a["converged"]:
        lines.append(f"converged: suggested modes N = {a['suggested_modes']} (every larger N in "
                     f"{a['modes_tested']} agrees within tol {a['tol']:g})")
    else:
        lines.append(f"NOT converged within modes {a['modes_tested']} at tol {a['tol']:g} "
                     "(suggested_modes = -1): the largest models tested still disagree")
    return "\n".join(lines)


def _orbit_cells(ds: xr.Dataset, i: int) -> str:
    p = int(ds["orbit_period"].values[i])
    return f"  {'-' if p == 0 else str(p):>1} {_fmt(ds['max_multiplier'].values[i], '.6f'):>8}"


def write_convergence(ds: xr.Dataset, path) -> str:
    """Write the convergence Dataset as netCDF4, atomically."""
    return write_netcdf(ds, path)
