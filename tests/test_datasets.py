"""Datasets that fit xarray and CF: every kind of file the package writes passes the IOOS
compliance checker (cf:1.11), no dimension shadows an xarray keyword, sweep files carry the
base scene, ``to_si`` against closed forms, and the timing sweep's impact counts and error
floors."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
import xarray as xr

import vibroimpact as vi
from vibroimpact.cli import main
from vibroimpact.io import read_netcdf
from vibroimpact.quantities import DIMENSIONLESS_NOTE, SCALES
from vibroimpact.scene import scene_from_dict
from vibroimpact.sweep import run_sweep, sweep_from_dict
from vibroimpact.sweep.cases import impact_errors
from vibroimpact.sweep.spec import XARRAY_KEYWORDS
from vibroimpact.units import si_factors

PI2 = math.pi**2
FORCED = """\
[beam]
modes = 4
damping = 0.02
[obstacle]
restitution = 0.8
[forcing]
amplitude = 72.0
omega = 9.869604401089358
[solver]
t_end = 1.0
"""
SWEEPS = {
    "bifurcation_both": '[sweep]\nparameter = "forcing.omega"\nvalues = [8.0, 10.0]\n'
                        'transient_periods = 4\nrecord_periods = 4\ncontinuation = "both"\n',
    "bifurcation_grid": '[sweep]\nparameter = "forcing.omega"\nvalues = [8.0, 10.0]\n'
                        'transient_periods = 4\nrecord_periods = 4\n[sweep.grid]\n'
                        'parameter = "forcing.amplitude"\nvalues = [60.0, 72.0]\n',
    "bifurcation_method": '[sweep]\nparameter = "solver.method"\nvalues = ["exact", "dopri5"]\n'
                          'transient_periods = 4\nrecord_periods = 4\n',
    "timing": 'kind = "timing"\n[sweep]\nlaws = ["impulse", "penalty"]\nmodes = [1, 3]\n'
              'repeats = 1\nerror_samples = 20\n',
}
def sweep(body: str, scene: str = FORCED) -> xr.Dataset:
    text = body + "\n" + scene
    return run_sweep(sweep_from_dict(tomllib.loads(text), text=text, source="test.toml"))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Every kind of file, written the way a user writes it: name -> (path, Dataset)."""
    tmp = tmp_path_factory.mktemp("files")
    base = tmp / "forced.toml"
    base.write_text(FORCED)
    scenes = {"simulation": FORCED, "simulation_samples": FORCED + "[output]\nsample_dt = 0.05\n",
              "simulation_penalty": FORCED.replace("restitution = 0.8", 'law = "penalty"')
              + "[output]\nsample_dt = 0.05\n"}
    out = {}
    for name, text in scenes.items():
        (tmp / f"{name}.toml").write_text(text)
        assert main(["simulate", str(tmp / f"{name}.toml"), "-o", str(tmp / f"{name}.nc"),
                     "--quiet"]) == 0
    for name, body in SWEEPS.items():
        (tmp / f"{name}.toml").write_text(body.replace("[sweep]", 'scene = "forced.toml"\n[sweep]', 1))
        assert main(["sweep", str(tmp / f"{name}.toml"), "-o", str(tmp / f"{name}.nc"),
                     "--jobs", "1", "--quiet"]) == 0
    assert main(["convergence", str(base), "--modes", "1..3", "-o", str(tmp / "convergence.nc"),
                 "--quiet"]) == 0
    (tmp / "continuation.toml").write_text(
        'scene = "forced.toml"\n[continuation]\nparameter = "forcing.omega"\nstart = 15.79\n'
        'stop = 16.2\nperiod = 1\nmax_points = 12\n')
    assert main(["continue", str(tmp / "continuation.toml"), "-o", str(tmp / "continuation.nc"),
                 "--quiet"]) == 0
    for name in [*scenes, *SWEEPS, "convergence", "continuation"]:
        out[name] = (tmp / f"{name}.nc", read_netcdf(tmp / f"{name}.nc"))
    return out


# --------------------------------------------------------------------------- CF


def checker_findings(path) -> list[str]:
    """Every failed check of compliance-checker cf:1.11 at every priority (errors, warnings
    and recommendations), and every exception the checker raised, one line each."""
    pytest.importorskip("compliance_checker")
    from compliance_checker.runner import CheckSuite

    CheckSuite.load_all_available_checkers()
    suite = CheckSuite()
    results, raised = suite.run_all(suite.load_dataset(str(path)), ["cf:1.11"])["cf:1.11"]
    found = [f"checker raised in {name}: {err}" for name, err in raised.items()]

    def walk(result):
        value = result.value
        failed = (value[0] < value[1]) if isinstance(value, tuple) else value is False
        if failed:
            found.extend(f"priority {result.weight}: {result.name}: {m}" for m in result.msgs)
        for child in result.children or ():
            walk(child)

    for result in results:
        walk(result)
    return found


def test_every_file_passes_the_cf_checker(files):
    for name, (path, _) in files.items():
        found = checker_findings(path)
        assert found == [], (name, found)


def test_cf_attributes_of_every_file(files):
    for name, (_, ds) in files.items():
        assert ds.attrs["Conventions"] == "CF-1.11", name
        assert ds.attrs["history"].startswith(f"vibroimpact {vi.__version__}: "), name
        assert ds.attrs["nondimensionalisation"] == DIMENSIONLESS_NOTE, name
        for var_name, var in ds.variables.items():
            if var.dtype.kind in "OUS" or "flag_values" in var.attrs:
                assert "units" not in var.attrs, (name, var_name)
            else:
                assert var.attrs.get("units"), (name, var_name)
            assert var.attrs.get("long_name"), (name, var_name)
            assert var.attrs.get("scale", "none") in SCALES, (name, var_name)


def test_files_read_back_identical(files, tmp_path):
    ds = sweep(SWEEPS["bifurcation_method"])
    vi.sweep.write_sweep(ds, tmp_path / "m.nc")
    xr.testing.assert_identical(read_netcdf(tmp_path / "m.nc"), ds)
    assert read_netcdf(tmp_path / "m.nc").indexes["solver_method"].tolist() == ["exact", "dopri5"]


# --------------------------------------------------------------------------- xarray


def test_no_dimension_shadows_an_xarray_keyword(files):
    for name, (_, ds) in files.items():
        assert not set(ds.variables) & set(XARRAY_KEYWORDS), name
        for dim in ds.dims:
            if ds.sizes[dim] == 0:                 # e.g. no sticking interval
                assert ds.isel(**{dim: slice(0, 1)}).sizes[dim] == 0, (name, dim)
                continue
            if dim in ds.indexes:
                picked = ds.sel(**{dim: ds[dim].values[0]})
            else:
                picked = ds.isel(**{dim: 0})
            assert dim not in picked.dims, (name, dim)
    method = files["bifurcation_method"][1]
    assert method.solver_method.attrs["scene_path"] == "solver.method"
    assert int(method.sel(solver_method="dopri5").status) == 0


# --------------------------------------------------------------------------- sweep attributes


def test_sweep_files_carry_the_base_scene(files):
    sim = files["simulation"][1]
    for name in ("bifurcation_both", "bifurcation_grid", "timing", "convergence"):
        ds = files[name][1]
        for key in ("obstacle_restitution", "beam_damping", "forcing_x", "solver_penetration_tol"):
            assert ds.attrs[key] == sim.attrs[key], (name, key)
        assert ds.attrs["scene_toml"] == sim.attrs["scene_toml"], name
    both = files["bifurcation_both"][1]
    assert "forcing_omega" not in both.attrs                 # swept: the coordinate instead
    assert both.omega.attrs["long_name"] == "forcing frequency"
    assert both.omega.attrs["scale"] == "frequency" and both.omega.attrs["units"] == "1"
    np.testing.assert_array_equal(both.omega_ratio.values, np.array([8.0, 10.0]) / PI2)
    assert both.omega_ratio.attrs["long_name"] == ("forcing frequency over the first natural "
                                                   "frequency")
    grid = files["bifurcation_grid"][1]
    assert grid.amplitude.attrs["long_name"] == "forcing amplitude"
    assert grid.amplitude.attrs["scale"] == "force"
    assert grid.omega_ratio.dims == ("omega",)


def test_dropped_modes_is_an_integer_array(files):
    dropped = files["simulation"][1].attrs["dropped_modes"]    # x_i = x_f = 0.5: even modes
    assert dropped.dtype.kind == "i"
    np.testing.assert_array_equal(dropped, [2, 4])
    one = vi.simulate(scene_from_dict(tomllib.loads(FORCED.replace("modes = 4", "modes = 1"))))
    assert one.attrs["dropped_modes"].size == 0 and one.attrs["dropped_modes"].dtype.kind == "i"


# --------------------------------------------------------------------------- SI units

L, EI, RHO_A, D = 2.0, 350.0, 7.5, 3e-3
T = math.sqrt(RHO_A * L**4 / EI)


def free_one_mode(t_end=0.4, sample_dt=0.01):
    """1 mode, at rest at w(x, 0) = -1.01 sin(pi x), R = 1: w(x_i, t) = -1.01 cos(pi^2 t)
    until the first impact at arccos(-1/1.01) / pi^2."""
    return scene_from_dict({"beam": {"modes": 1}, "initial": {"displacement": [-1.01]},
                            "solver": {"t_end": t_end}, "output": {"sample_dt": sample_dt}})


def test_to_si_impact_times_frequency_and_state_closed_form():
    ds = vi.simulate(free_one_mode())
    si = vi.to_si(ds, L, EI, RHO_A, D)
    t1 = math.acos(-1 / 1.01) / PI2
    assert float(si.impact_time[0]) == pytest.approx(t1 * T, rel=1e-12)
    assert si.impact_time.attrs["units"] == "s"
    assert float(si.natural_frequency[0]) == pytest.approx(PI2 / T, rel=1e-14)
    assert si.natural_frequency.attrs["units"] == "rad s-1"
    before = si.t.values < t1 * T
    t = si.t.values[before]
    np.testing.assert_allclose(t, ds.t.values[before] * T, rtol=1e-15)
    np.testing.assert_allclose(si.w.values[before], -1.01 * D * np.cos(PI2 * t / T), atol=1e-14 * D)
    np.testing.assert_allclose(si.w_dot.values[before], 1.01 * D * PI2 / T * np.sin(PI2 * t / T),
                               atol=1e-13 * D / T)
    np.testing.assert_allclose(si.eta.values[before, 0], si.w.values[before] / math.sqrt(2),
                               rtol=1e-14)
    assert si.w.attrs["units"] == "m" and si.w_dot.attrs["units"] == "m s-1"
    # the impulse changes the modal momentum: rho A L dq' = P W(X_i), W = sqrt(2) sin(pi X/L)
    jump = float(si.velocity_after[0] - si.velocity_before[0])
    assert float(si.impulse[0]) == pytest.approx(jump * RHO_A * L / 2.0, rel=1e-12)
    assert si.impulse.attrs["units"] == "N s"
    assert si.attrs["si_length"] == L and si.attrs["si_gap"] == D
    assert "to_si" in si.attrs["si_conversion"]
    assert ds.impact_time.attrs["units"] == "1"               # a copy: the input is unchanged


def test_to_si_energy_is_the_beams_energy_from_the_si_field():
    """E = 1/2 int_0^L (rho A w_t^2 + EI w_XX^2) dX, from the SI modal shapes of a state."""
    scene = scene_from_dict(tomllib.loads(FORCED + "[output]\nsample_dt = 0.1\n"))
    si = vi.to_si(vi.simulate(scene), L, EI, RHO_A, D)
    X, weights = np.polynomial.legendre.leggauss(64)
    X, weights = (X + 1.0) * L / 2.0, weights * L / 2.0
    j = si.mode.values[:, None]
    shapes = math.sqrt(2) * np.sin(j * math.pi * X / L)             # (mode, X)
    for k in (3, 7):
        q, dq = si.eta.values[k], si.eta_dot.values[k]
        w_t = dq @ shapes
        w_xx = -(q * (si.mode.values * math.pi / L) ** 2) @ shapes
        energy = 0.5 * np.sum(weights * (RHO_A * w_t**2 + EI * w_xx**2))
        assert float(si.energy[k]) == pytest.approx(energy, rel=1e-12)
    assert si.energy.attrs["units"] == "J"
    at_stop = math.sqrt(2) * np.sin(si.mode.values * math.pi * 0.5)   # x_i = 0.5
    np.testing.assert_allclose(si.w.values, si.eta.values @ at_stop, rtol=1e-12, atol=1e-15 * D)


def test_to_si_sweeps_and_bad_arguments(files):
    both = files["bifurcation_both"][1]
    si = vi.to_si(both, L, EI, RHO_A, D)
    np.testing.assert_allclose(si.omega.values, both.omega.values / T, rtol=1e-15)
    assert si.omega.attrs["units"] == "rad s-1"
    np.testing.assert_array_equal(si.omega_ratio.values, both.omega_ratio.values)
    np.testing.assert_allclose(si.strobe_w.values, both.strobe_w.values * D, rtol=1e-15)
    np.testing.assert_array_equal(si.wall_time.values, both.wall_time.values)   # seconds already
    f = si_factors(L, EI, RHO_A, D)
    assert f.keys() == SCALES.keys()
    assert f["energy"] == pytest.approx(f["force"] * D) and f["impulse"] == pytest.approx(f["force"] * T)
    timing = vi.to_si(files["timing"][1], L, EI, RHO_A, D)
    assert timing.impact_time_error.attrs["units"] == "s" and timing.error.attrs["units"] == "m"
    args = dict(length=L, bending_stiffness=EI, mass_per_length=RHO_A, gap=D)
    for name in args:
        for bad in (0.0, -1.0, math.nan, math.inf, "x", True):
            with pytest.raises(ValueError, match=f"to_si: {name} = ") as err:
                vi.to_si(both, **{**args, name: bad})
            assert "\n" not in str(err.value) and "None" not in str(err.value)
    with pytest.raises(ValueError, match="in SI units already"):
        vi.to_si(si, **args)
    old = both.copy(deep=True)
    for var in old.variables.values():
        var.attrs.pop("scale", None)
    with pytest.raises(ValueError, match="no variable has a scale attribute"):
        vi.to_si(old, **args)


# --------------------------------------------------------------------------- timing


def test_missed_and_extra_impacts_are_unmatched_counts():
    def rows(times):
        out = np.zeros((len(times), 8))
        out[:, 0] = times
        out[:, 1] = -1.0
        return out

    ref = rows([1.0, 2.0, 3.0])
    assert impact_errors(ref, rows([1.0, 2.0, 2.0001, 3.0]))[1:3] == (0.0, 1.0)
    assert impact_errors(ref, rows([1.0, 3.0]))[1:3] == (1.0, 0.0)
    assert impact_errors(ref, rows([1.0, 2.5, 2.6, 2.7, 3.0]))[1:3] == (0.0, 2.0)  # 2 <-> 2.5
    assert impact_errors(ref, rows([1.0, 1.1, 3.0]))[1:3] == (1.0, 1.0)   # 2 -> 1.1 -> 1
    assert impact_errors(ref, rows([]))[1:3] == (3.0, 0.0)
    assert impact_errors(rows([]), ref)[1:3] == (0.0, 3.0)


SENSITIVE = """\
[beam]
modes = 8
[obstacle]
restitution = 0.8
[forcing]
amplitude = 72.0
omega = 16.08
[solver]
t_end = {t_end}
"""
FLOORS = ("error_floor", "impact_time_error_floor", "state_error_floor", "energy_error_floor")


def floors(scene: str) -> xr.Dataset:
    return sweep('kind = "timing"\n[sweep]\nlaws = ["impulse"]\nmethods = ["exact"]\n'
                 'modes = [{m}]\nrepeats = 1\nerror_samples = 50\n'.format(
                     m=tomllib.loads(scene)["beam"]["modes"]), scene)


def test_error_floor_grows_on_the_sensitive_scene():
    short, long = (floors(SENSITIVE.format(t_end=t)) for t in (1.0, 5.0))
    for name in FLOORS:
        assert short[name].dims == ("law", "modes")
        assert short[name].attrs["long_name"] and "ulps" in short[name].attrs["long_name"]
        a, b = float(short[name].squeeze()), float(long[name].squeeze())
        assert 0.0 < a < b, (name, a, b)
    assert float(long.impact_time_error_floor.squeeze()) > 1e-10       # chaotic by t = 5
    assert long.impact_time_error_floor.attrs["scale"] == "time"


def test_error_floor_is_tiny_on_a_benign_scene():
    benign = floors('[beam]\nmodes = 1\n[initial]\ndisplacement = [-1.01]\n[solver]\nt_end = 1.0\n')
    assert int(benign.impacts.squeeze()) > 0
    for name in FLOORS:
        assert 0.0 <= float(benign[name].squeeze()) < 1e-12, name
