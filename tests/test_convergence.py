"""Modal convergence: closed forms for U(N) and the first impact, a case that converges clearly
(checked against the closed-form forced response), one that does not, and the CLI."""

import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import vibroimpact as vi
from vibroimpact.cli import main
from vibroimpact.convergence import (convergence_table, next_distinct, parse_modes,
                                     suggest_modes)
from vibroimpact.engine import prepare
from vibroimpact.scene import scene_from_dict, with_value

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from naive import naive_simulate  # noqa: E402

SWEEPS = pathlib.Path(__file__).resolve().parents[1] / "src" / "vibroimpact" / "examples"
FREE = SWEEPS / "free_vibration.toml"
FORCED = SWEEPS / "forced_resonance.toml"


def _unit_velocity(n, x):
    """U(N) = sum_j 2 sin^2(j pi x) = N + 1/2 - sin((2N + 1) pi x) / (2 sin(pi x))."""
    return n + 0.5 - math.sin((2 * n + 1) * math.pi * x) / (2 * math.sin(math.pi * x))


# --------------------------------------------------------------------------- arguments


def test_parse_modes():
    assert parse_modes("1..4") == (1, 2, 3, 4)
    assert parse_modes(" 8, 2,4 ") == (2, 4, 8)
    assert parse_modes([3, 1]) == (1, 3)
    for bad, what in [("0..4", "out of range"), ("4..2", "greater"), ("3..3", "greater"),
                      ("1,,2", "expected a range"), ("a..4", "not an integer"), ("2,2", "twice"),
                      ("5", "at least two"), ("1..99999", "out of range")]:
        with pytest.raises(ValueError, match=what):
            parse_modes(bad)


def test_suggest_modes_and_next_distinct():
    assert list(next_distinct([1, 1, 2, 2, 3])) == [2, 2, 4, 4, -1]
    modes = (1, 2, 3, 4, 5)
    assert suggest_modes(modes, [False, False, True, True, None]) == 3
    assert suggest_modes(modes, [True, True, True, True, None]) == 1
    assert suggest_modes(modes, [True, True, True, False, None]) == -1
    assert suggest_modes(modes, [True, False, True, None, None]) == 3
    assert suggest_modes(modes, [None] * 5) == -1


# --------------------------------------------------------------------------- physics


def test_unit_velocity_matches_closed_form():
    for x in (0.5, 0.3):
        scene = with_value(vi.load_scene(FREE), "obstacle.x", x)
        ds = vi.run_convergence(scene, "1..9", t_end=0.05)
        expected = [_unit_velocity(n, x) for n in range(1, 10)]
        np.testing.assert_allclose(ds["unit_velocity"].values, expected, rtol=1e-13)
    # at x_i = 0.5: 2 per odd mode
    assert list(ds["modes"].values) == list(range(1, 10))


def test_first_impact_energy_loss_shrinks_with_modes_as_one_over_U():
    """Free first-mode state, R = 0.8: the first impact is the same for every N (only mode 1
    moves before it) and loses (1 - R^2) v^2 / (2 U(N))."""
    r = 0.8
    scene = with_value(vi.load_scene(FREE), "obstacle.restitution", r)
    ds = vi.run_convergence(scene, "1..12", t_end=1.0)
    t1 = math.acos(-1.0 / 1.01) / math.pi**2
    v1 = 1.01 * math.pi**2 * math.sin(math.pi**2 * t1)
    np.testing.assert_allclose(ds["impact_time"].values[:, 0], t1, rtol=1e-13)
    np.testing.assert_allclose(ds["velocity_before"].values[:, 0], v1, rtol=1e-12)
    u = ds["unit_velocity"].values
    np.testing.assert_allclose(ds["energy_loss"].values[:, 0], (1 - r * r) * v1**2 / (2 * u), rtol=1e-11)
    np.testing.assert_allclose(ds["impulse"].values[:, 0], -(1 + r) * v1 / u, rtol=1e-12)
    odd = ds["energy_loss"].values[::2, 0]
    assert np.all(np.diff(odd) < 0)                       # strictly decreasing with N (odd N)
    assert np.all(np.diff(ds["energy_loss_mean"].values[::2]) < 0)


def test_each_modal_truncation_against_an_independent_full_model():
    """x_i = x_f = 0.5: even modes cannot be excited and the engine drops them; the naive
    reference (DOP853, every mode kept) must give the same impacts for every N, so N = 2k
    impacts like N = 2k - 1 for a reason the engine does not decide.  Each N is compared
    with the next N that simulates more modes."""
    modes = range(1, 7)
    ds = vi.run_convergence(vi.load_scene(FORCED), list(modes), t_end=2.0)
    for i, n in enumerate(modes):
        ref = naive_simulate(n, 0.5, R=1.0, F=72.0, x_f=0.5, Omega=math.pi**2, t_end=2.0,
                             rtol=1e-12, atol=1e-12)
        assert int(ds["impacts"].values[i]) == ref["impact_time"].size, n
        first = ds["impact_time"].values[i]          # the first k, k the smallest count
        np.testing.assert_allclose(first, ref["impact_time"][:first.size], rtol=0, atol=1e-8)
        assert int(ds["modes_simulated"].values[i]) == (n + 1) // 2
    assert list(ds["compared_with"].values) == [3, 3, 5, 5, -1, -1]
    assert list(ds["agrees_with_next"].values[-2:]) == [-1, -1]


def test_unit_velocity_against_closed_form_up_to_32_modes():
    """U(N) at midspan, N = 1..32, against the closed form (2 per odd mode)."""
    scene = vi.load_scene(FORCED)
    for n in range(1, 33):
        got = prepare(with_value(scene, "beam.modes", n)).unit_velocity
        assert got == pytest.approx(_unit_velocity(n, 0.5), rel=4e-15, abs=0), n


def _forced_strobe(n, amp, omega, times):
    """Closed-form forced response from rest, no impacts: w and w_t at x = 0.5."""
    j = np.arange(1, n + 1)
    wj = (j * math.pi) ** 2
    phi = math.sqrt(2.0) * np.sin(j * math.pi * 0.5)
    phi[np.abs(phi) < 1e-12] = 0.0
    c = phi * phi * amp / (wj**2 - omega**2)
    w = np.sin(omega * times)[:, None] - (omega / wj) * np.sin(np.outer(times, wj))
    v = omega * (np.cos(omega * times)[:, None] - np.cos(np.outer(times, wj)))
    return w @ c, v @ c


def test_suggested_modes_on_a_clearly_converging_case():
    """Forcing too weak to reach the stop: the strobe state converges like 1/N^4, and the
    suggested N must be what the closed-form response gives."""
    amp, omega, t_end, tol = 20.0, 15.0, 5.0, 1e-3
    scene = scene_from_dict({"forcing": {"amplitude": amp, "x": 0.5, "omega": omega},
                             "solver": {"t_end": t_end}})
    modes = list(range(1, 13))
    ds = vi.run_convergence(scene, modes, tol=tol)
    assert ds["impacts"].values.tolist() == [0] * 12
    period = 2 * math.pi / omega
    times = np.arange(1, int(t_end / period + 1e-9) + 1) * period
    states = {n: _forced_strobe(n, amp, omega, times) for n in modes}
    for i, n in enumerate(modes):
        np.testing.assert_allclose(ds["strobe_time"].values[i], times, rtol=1e-14)
        np.testing.assert_allclose(ds["strobe_w"].values[i], states[n][0], atol=1e-11)
        np.testing.assert_allclose(ds["strobe_v"].values[i], states[n][1], atol=1e-9)
    # direct comparison: odd N only (even modes are not excited), each with the next odd N
    agree = []
    for n in modes:
        nxt = n + 2 if n % 2 else n + 1              # the next N with one more excitable mode
        if nxt > modes[-1]:
            agree.append(None)
            continue
        a = np.concatenate([states[n][0], states[n][1] / math.pi**2])
        b = np.concatenate([states[nxt][0], states[nxt][1] / math.pi**2])
        change = np.max(np.abs(b - a)) / max(1.0, np.max(np.abs(a)), np.max(np.abs(b)))
        agree.append(bool(change <= tol))
    expected = suggest_modes(modes, agree)
    assert expected == 5
    assert ds.attrs["suggested_modes"] == expected and ds.attrs["converged"] == 1
    assert "converged: suggested modes N = 5" in convergence_table(ds)


def test_not_converged_is_reported():
    ds = vi.run_convergence(vi.load_scene(FREE), "1..6", tol=1e-12, t_end=2.0)
    assert ds.attrs["converged"] == 0 and ds.attrs["suggested_modes"] == -1
    assert "NOT converged within modes 1..6" in convergence_table(ds)


def test_parallel_matches_serial():
    scene = vi.load_scene(FORCED)
    a = vi.run_convergence(scene, "1,3,5,7", t_end=1.0, jobs=1)
    b = vi.run_convergence(scene, "1,3,5,7", t_end=1.0, jobs=2)
    xr.testing.assert_identical(a, b)


# --------------------------------------------------------------------------- CLI


def test_cli_writes_dataset_and_figure(tmp_path, capsys):
    out, fig = tmp_path / "conv.nc", tmp_path / "conv.png"
    rc = main(["convergence", str(FREE), "--modes", "1..6", "-o", str(out), "--figure", str(fig),
               "--t-end", "1", "--tol", "1e-2"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "NOT converged" in text and f"wrote {out}" in text and f"wrote {fig}" in text
    ds = vi.open_results(out)
    assert ds.attrs["kind"] == "convergence" and ds.attrs["tol"] == 1e-2
    assert ds.sizes["modes"] == 6 and ds["impact_time"].dims == ("modes", "impact")
    for name in ("impact_time", "energy_loss", "change_strobe", "unit_velocity"):
        assert "long_name" in ds[name].attrs and "units" in ds[name].attrs
    assert fig.stat().st_size > 1000


@pytest.mark.parametrize("extra, message", [
    (["--modes", "0..4"], "--modes 0..4"),
    (["--modes", "4..2"], "greater than its start"),
    (["--modes", "1,x"], "not an integer"),
    (["--tol", "0"], "--tol"),
    (["--tol=-1e-3"], "--tol"),
    (["--t-end", "-2"], "solver.t_end"),
    (["--figure", "f.gif"], "unknown figure format"),
])
def test_cli_bad_arguments_exit_2_before_work(tmp_path, capsys, extra, message):
    out = tmp_path / "c.nc"
    assert main(["convergence", str(FREE), "-o", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_cli_scene_errors_one_line_no_output(tmp_path):
    scene = tmp_path / "modal.toml"
    scene.write_text("[beam]\nmodes = 4\n[initial]\nmodal_displacement = [-0.7, 0.0, 0.0, 0.0]\n")
    out = tmp_path / "c.nc"
    proc = subprocess.run([sys.executable, "-m", "vibroimpact.cli", "convergence", str(scene),
                           "--modes", "4..6", "-o", str(out)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "beam.modes = 5" in lines[0] and "modal_displacement" in lines[0]
    assert not out.exists()
    assert main(["convergence", str(tmp_path / "missing.toml")]) == 2
    assert main(["convergence", str(FREE), "-o", str(tmp_path / "no" / "c.nc")]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["modal.toml"]


# --------------------------------------------------------------------------- multipliers


def test_each_n_reports_the_multipliers_of_the_orbit_it_settles_on():
    """Forced at 1.2 omega_1 with the stop and force at mid-span: N = 1 settles on the one-mode
    impact oscillator's period-1 orbit, whose multipliers are the closed form's (1e-10,
    tests/naive_orbits.py); N = 3 settles on a period-2 orbit (the impact sequence changes
    with N), an attractor, so every |mu| < 1; an unforced scene says why it has none."""
    from naive_orbits import ImpactOscillator

    pi2 = math.pi**2
    scene = scene_from_dict({"beam": {"modes": 1, "damping": 0.02},
                             "obstacle": {"x": 0.5, "restitution": 0.8},
                             "forcing": {"amplitude": 72.0, "x": 0.5, "omega": 1.2 * pi2},
                             "solver": {"t_end": 100.0}})
    ds = vi.run_convergence(scene, "1,3")
    assert list(ds.orbit_period.values) == [1, 2]
    assert list(ds.multiplier_status.values) == ["", ""]
    osc = ImpactOscillator(pi2, 0.02, math.sqrt(2.0) * 72.0, 1.2 * pi2, 0.8, 1.0 / math.sqrt(2.0))
    (tau, u), = osc.orbits()
    expected = osc.multipliers(tau, u)
    one = ds.sel(modes=1)
    mu = one.multiplier_abs.values[:2] * np.exp(1j * one.multiplier_arg.values[:2])
    order = lambda m: m[np.lexsort((m.imag, m.real))]  # noqa: E731
    assert np.max(np.abs(order(mu) - order(expected))) <= 1e-10
    assert np.all(np.isnan(one.multiplier_abs.values[2:]))          # one simulated mode
    three = ds.sel(modes=3)
    assert np.all(np.isfinite(three.multiplier_abs.values))
    assert 0.0 < float(three.max_multiplier) < 1.0
    assert float(one.change_max_multiplier) == pytest.approx(
        abs(float(three.max_multiplier) - float(one.max_multiplier)), rel=1e-12)
    assert "p  |mu|max" in convergence_table(ds)
    free = vi.run_convergence(with_value(scene, "forcing.amplitude", 0.0), "1,3", t_end=0.5)
    assert free.multiplier_status.values[0].startswith("not a periodic scene")
    assert np.all(np.isnan(free.multiplier_abs.values))
