"""Continuation of periodic orbits: the one-mode impact oscillator's branch, fold and
multipliers against its independent closed form (tests/naive_orbits.py); on the default
sweep's scene, the located special points against the frequencies where the brute-force
sweeps jump; bad continuation files; the CLI, the branch dataset and its figure."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
import scipy.optimize

import vibroimpact as vi
from vibroimpact.cli import main
from vibroimpact.continuation import continuation_from_dict, load_continuation, run_continuation
from vibroimpact.examples import path as example_path
from vibroimpact.io import read_netcdf
from vibroimpact.scene import scene_from_dict, with_value
from vibroimpact.sweep import run_sweep, sweep_from_dict

from naive_orbits import ImpactOscillator

PI2 = math.pi**2


def oscillator(ratio):
    """The one-mode beam's naive twin (phi = sqrt 2 at x = 0.5: eta' -> -R eta')."""
    return ImpactOscillator(PI2, 0.02, math.sqrt(2.0) * 72.0, ratio * PI2, 0.8,
                            1.0 / math.sqrt(2.0))


ONE_MODE = scene_from_dict({"beam": {"modes": 1, "damping": 0.02},
                            "obstacle": {"x": 0.5, "restitution": 0.8},
                            "forcing": {"amplitude": 72.0, "x": 0.5, "omega": 1.8 * PI2}})


def naive_fold(window):
    """The ratio where the stable and unstable one-impact orbits meet: the largest value of
    the matching residual over the impact time (between the two roots) reaches zero.  An
    error of the maximiser enters the residual only to second order."""
    def peak(ratio):
        osc = oscillator(ratio)
        best = scipy.optimize.minimize_scalar(lambda t: -osc.residual(t), bounds=window,
                                              method="bounded", options={"xatol": 1e-10})
        return osc.residual(best.x)
    return scipy.optimize.brentq(peak, 1.85, 1.9, xtol=1e-15, rtol=1e-15)


def sorted_mu(mu):
    mu = np.asarray(mu)
    return mu[np.lexsort((mu.imag, mu.real))]


@pytest.fixture(scope="module")
def one_mode_branch():
    osc = oscillator(1.8)
    (tau, u), (tau_u, u_u) = sorted(osc.orbits(), key=lambda o: -o[1])   # stable first
    x0 = osc.phase_zero_state(tau, u)
    ds = vi.continuation(ONE_MODE, "forcing.omega", 1.8 * PI2, 1.95 * PI2,
                         state=(x0[:1], x0[1:]))
    return ds, (min(tau, tau_u) - 0.02, max(tau, tau_u) + 0.02), osc.phase_zero_state(tau_u, u_u)


def test_one_mode_fold_matches_the_closed_form(one_mode_branch):
    """Followed up from the stable orbit, the branch turns at the fold (located along the
    branch) where the naive orbits meet, 1e-9 in Omega / omega_1, with a multiplier +1 there,
    and comes back to 1.8 omega_1 on the unstable orbit."""
    ds, window, unstable = one_mode_branch
    assert list(ds.special_kind.values) == ["fold"]
    fold = naive_fold(window)
    assert abs(float(ds.special_omega_ratio[0]) - fold) <= 1e-9
    mu = ds.special_multiplier_abs.values[0] * np.exp(1j * ds.special_multiplier_arg.values[0])
    assert np.min(np.abs(mu - 1.0)) <= 1e-6
    assert ds.attrs["end_reason"].startswith("came back to continuation.start")
    last = ds.isel(point=-1)
    assert float(last.omega_ratio) == pytest.approx(1.8, abs=1e-12)
    state = np.array([float(last.eta[0]), float(last.eta_dot[0])])
    assert np.max(np.abs(state - unstable)) <= 1e-10 * np.max(np.abs(unstable))
    assert int(last.stable) == 0 and int(ds.isel(point=0).stable) == 1


def test_one_mode_branch_points_and_multipliers_match_the_closed_form(one_mode_branch):
    """Every regular point of the branch is a naive orbit at its frequency (phase-0 state and
    impact time 1e-10) and has its multipliers (1e-10), stable before the fold only."""
    ds, _, _ = one_mode_branch
    fold = float(ds.special_omega_ratio[0])
    checked = 0
    for i in range(0, ds.sizes["point"], 3):
        p = ds.isel(point=i)
        ratio = float(p.omega_ratio)
        if abs(ratio - fold) < 2e-3 or p.bifurcation.item():
            continue
        osc = oscillator(ratio)
        orbits = osc.orbits()
        tau, u = min(orbits, key=lambda o: abs(o[0] - float(p.impact_time[0])))
        assert abs(float(p.impact_time[0]) - tau) <= 1e-10
        x0 = osc.phase_zero_state(tau, u)
        state = np.array([float(p.eta[0]), float(p.eta_dot[0])])
        assert np.max(np.abs(state - x0)) <= 1e-10 * np.max(np.abs(x0))
        mu = p.multiplier_abs.values * np.exp(1j * p.multiplier_arg.values)
        expected = osc.multipliers(tau, u)
        assert np.max(np.abs(sorted_mu(mu) - sorted_mu(expected))) <= 1e-10
        assert int(p.stable) == int(np.max(np.abs(expected)) < 1.0)
        checked += 1
    assert checked >= 8


# --------------------------------------------------------------------------- default scene


def onsets(x, values):
    """(x before, x after) of each change of ``values`` along the grid x."""
    change = np.flatnonzero(values[1:] != values[:-1])
    return [(x[i], x[i + 1]) for i in change]


@pytest.fixture(scope="module")
def default_scene():
    """The two shipped branches and a coarse sweep of the same scene (1.5-1.8, h = 0.004)."""
    text = example_path("bifurcation_omega").read_text()
    data = tomllib.loads(text)
    data["sweep"].update(start=1.5 * PI2, stop=1.8 * PI2, num=76, stability=False)
    sweep = run_sweep(sweep_from_dict(data, text=text, source="coarse.toml"))
    impacting = run_continuation(load_continuation(example_path("continuation_omega")))
    free = run_continuation(load_continuation(example_path("continuation_omega_free")))
    return sweep, impacting, free


def specials(ds, kind):
    return ds.special_omega_ratio.values[ds.special_kind.values == kind]


def test_special_points_are_where_the_sweeps_jump(default_scene):
    """Up, the sweep leaves the impacting period-1 orbit between two grid points that hold
    the branch's Neimark-Sacker point, the fold one spacing further at most; down, it leaves
    the non-impacting orbit between two grid points that hold that orbit's grazing; the
    period-2 window of the upward sweep starts and ends at the branch's period doublings."""
    sweep, impacting, free = default_scene
    x = sweep.omega_ratio.values
    h = x[1] - x[0]
    up, down = sweep.sel(direction="up"), sweep.sel(direction="down")
    impacts_up = up.orbit_impacts.values
    (jump_lo, jump_hi), = [o for o in onsets(x, impacts_up == 0) if o[0] > 1.6]
    ns, = [v for v in specials(impacting, "neimark_sacker") if v > 1.6]
    fold, = specials(impacting, "fold")
    assert jump_lo <= ns <= jump_hi
    assert jump_lo <= fold <= jump_hi + h
    (free_lo, free_hi), = [o for o in onsets(x, down.orbit_impacts.values == 0) if o[0] > 1.55]
    grazing, = specials(free, "grazing")
    assert free_lo <= grazing <= free_hi
    assert free.attrs["impacts_per_orbit"] == 0 and free.stable.values.all()
    period_up = up.orbit_period.values
    doublings = sorted(specials(impacting, "period_doubling"))[::2]   # the stable part's: 1.528, 1.579
    first_one = np.flatnonzero(x > 1.55)[np.flatnonzero(period_up[x > 1.55] == 1)[0]]
    left = np.flatnonzero(period_up != 1)[0]
    assert x[left - 1] <= doublings[0] <= x[left]
    assert x[first_one - 1] - h <= doublings[1] <= x[first_one]


def test_stable_part_is_what_the_upward_sweep_settles_on(default_scene):
    """Where the upward sweep settles on a period-1 orbit with two impacts, the nearest point
    of the branch (before its fold) is stable and lies on that orbit: shooting from its state
    at the sweep's frequency lands on the sweep's last stroboscopic state (the engine's
    brute-force simulation)."""
    sweep, impacting, _ = default_scene
    up = sweep.sel(direction="up")
    base = load_continuation(example_path("continuation_omega")).base
    fold_at = int(impacting.special_point.values[impacting.special_kind.values == "fold"][0])
    first = impacting.isel(point=slice(0, fold_at + 1))
    xb = first.omega_ratio.values
    assert np.all(np.diff(xb) > 0)
    changes = impacting.special_omega_ratio.values
    checked = 0
    for i, x in enumerate(sweep.omega_ratio.values):
        if up.orbit_period.values[i] != 1 or up.orbit_impacts.values[i] != 2:
            continue
        j = int(np.argmin(np.abs(xb - x)))
        if np.any((changes - x) * (changes - xb[j]) <= 0.0):
            continue                 # a special point between x and the nearest branch point
        assert first.stable.values[j] == 1, x
        orbit = vi.periodic_orbit(with_value(base, "forcing.omega", float(sweep.omega[i])),
                                  guess=(first.eta.values[j], first.eta_dot.values[j]))
        assert orbit.converged and orbit.stable and orbit.impact_times.size == 2, x
        settled = np.concatenate([up.eta_last.values[i], up.eta_dot_last.values[i]])
        found = np.concatenate([orbit.eta, orbit.deta])
        assert np.max(np.abs(found - settled)) <= 1e-5 * np.max(np.abs(settled)), x
        checked += 1
    assert checked >= 20


def test_branch_ends_at_grazing_with_a_zero_impact_velocity(default_scene):
    _, impacting, _ = default_scene
    assert impacting.attrs["end_reason"].startswith("grazing")
    assert impacting.special_kind.values[-1] == "grazing"
    assert "impact velocity" in impacting.special_detail.values[-1]
    assert abs(float(impacting.min_impact_velocity[-1])) <= 1e-9
    assert np.all(impacting.min_impact_velocity.values[:-1] > 0.0)
    assert int(impacting.impacts_per_orbit[0]) == 2


# --------------------------------------------------------------------------- files, CLI


BASE = """\
[beam]
modes = 2
damping = 0.02
[obstacle]
restitution = 0.8
[forcing]
amplitude = 72.0
omega = 15.0
"""
GOOD = {"parameter": "forcing.omega", "start": 15.79, "stop": 16.2, "period": 1}


def spec_of(table, text=BASE, **top):
    data = tomllib.loads(text)
    data.update(top)
    if table is not None:
        data["continuation"] = table
    return continuation_from_dict(data, source="c.toml")


@pytest.mark.parametrize("table, top, message", [
    (None, {}, r"^continuation: missing \[continuation\] table"),
    ({**GOOD, "max_point": 9}, {},
     r"^continuation\.max_point: unknown key; did you mean 'max_points'\? \(allowed: "),
    ({k: v for k, v in GOOD.items() if k != "period"}, {}, r"^continuation\.period: missing"),
    ({**GOOD, "parameter": "beam.modes"}, {},
     r"^continuation\.parameter = 'beam\.modes': must be a real-valued field"),
    ({**GOOD, "parameter": "solver.t_end"}, {},
     r"^continuation\.parameter = 'solver\.t_end': must be a real-valued field"),
    ({**GOOD, "parameter": "forcing.omgea"}, {}, r"^continuation\.parameter: .*omega"),
    ({**GOOD, "stop": 15.79}, {}, r"^continuation\.stop = 15\.79: must differ from"),
    ({**GOOD, "start": "fast"}, {}, r"^continuation\.start = 'fast': must be"),
    ({**GOOD, "start": 0.0}, {}, r"^continuation\.start = 0(\.0)?: must be > 0 along"),
    ({**GOOD, "parameter": "obstacle.restitution", "start": 0.5, "stop": 1.5}, {},
     r"^continuation\.stop: obstacle\.restitution = 1\.5: must be"),
    ({**GOOD, "period": 0}, {}, r"^continuation\.period = 0: must be"),
    ({**GOOD, "step": -1.0}, {}, r"^continuation\.step = -1(\.0)?: must be a finite number > 0$"),
    ({**GOOD, "max_points": 1}, {}, r"^continuation\.max_points = 1: must be"),
    ({**GOOD, "state": [1.0, 2.0]}, {}, r"^continuation\.state = \[1(\.0)?, 2(\.0)?\]: must be "),
    ({**GOOD, "state": [[0.0, 0.0], [0.0, True]]}, {}, r"^continuation\.state\[1\]\[1\] = True"),
    (GOOD, {"sweep": {}}, r"^sweep: unknown key or table"),
    (GOOD, {"scene": "x.toml"}, r"^scene and \[beam\] cannot be combined"),
])
def test_bad_continuation_files_get_one_line_errors(table, top, message):
    with pytest.raises(ValueError, match=message) as err:
        spec_of(table, **top)
    assert "\n" not in str(err.value) and "None" not in str(err.value)


def test_unsupported_laws_and_methods_are_refused():
    with pytest.raises(ValueError, match=r"^obstacle\.law = 'penalty': continuation supports"):
        spec_of(GOOD, BASE.replace("restitution = 0.8", 'law = "penalty"'))
    with pytest.raises(ValueError, match=r"^solver\.method = 'dopri5': continuation supports"):
        spec_of(GOOD, BASE + '[solver]\nmethod = "dopri5"\n')


def test_cli_continue_writes_a_branch_and_refuses_bad_files(tmp_path, capsys):
    good = tmp_path / "c.toml"
    good.write_text(BASE + "[continuation]\nparameter = \"forcing.omega\"\nstart = 15.79\n"
                    "stop = 16.2\nperiod = 1\nmax_points = 30\n")
    out = tmp_path / "b.nc"
    assert main(["continue", str(good), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "branch of period-1 orbits" in printed and f"wrote {out}" in printed
    ds = vi.open_results(out)
    assert vi.analysis.result_kind(ds) == "continuation" and ds.attrs["kind"] == "continuation"
    assert ds.sizes["point"] >= 2 and ds.omega.dims == ("point",)
    assert set(ds.bifurcation.values) <= {"", "fold", "period_doubling", "neimark_sacker",
                                          "grazing"}
    bad = tmp_path / "bad.toml"
    bad.write_text(good.read_text().replace("period = 1", "period = 1.5"))
    assert main(["continue", str(bad), "-o", str(tmp_path / "x.nc")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"vibroimpact: error: {bad}: continuation.period = 1.5")
    assert err.count("\n") == 1 and not (tmp_path / "x.nc").exists()


def test_branch_figure_over_a_sweep(default_scene, tmp_path):
    pytest.importorskip("matplotlib")
    from vibroimpact.plot import plot_dataset

    sweep, impacting, free = default_scene
    out = plot_dataset(impacting, tmp_path / "c.png", dpi=60, over=[sweep, free])
    caption = (tmp_path / "c.txt").read_text()
    assert out.endswith("c.png") and "fold at Ω/ω₁ = 1.697" in caption
    assert "grazing at Ω/ω₁ = 1.5651" in caption
    assert "followed down, it gets onto the stop between" in caption
    with pytest.raises(ValueError, match=r"^--over: only with a continuation dataset"):
        plot_dataset(sweep, tmp_path / "s.png", over=[impacting])
    with pytest.raises(ValueError, match=r"^--over: a bifurcation sweep of forcing\.omega"):
        bad = sweep.assign_attrs(parameter="forcing.amplitude")
        plot_dataset(impacting, tmp_path / "d.png", over=[bad])


def test_a_branch_point_is_reported_not_guessed():
    """The period-2 orbit at 0.6 omega_1 (default scene) is followed up to where it meets its
    own time-shifted copy and the period-1 orbit it doubled from: a branch point of the
    period-2 shooting system.  No point of the branch zeroes the fold test there, so the
    branch ends saying so, with no special point made up."""
    base = load_continuation(example_path("continuation_omega")).base
    ds = vi.continuation(with_value(base, "forcing.omega", 0.6 * PI2), "forcing.omega",
                         0.6 * PI2, 0.7 * PI2, period=2)
    assert ds.attrs["end_reason"].startswith("not located: a fold test function changes sign")
    assert ds.sizes["special"] == 0 and set(ds.bifurcation.values) == {""}
    assert ds.stable.values.all() and float(ds.omega_ratio.max()) < 0.601
