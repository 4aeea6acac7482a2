"""Branch switching at a period doubling, on the default sweep's scene (continuation_omega:
the impacting period-1 orbit from 1.5 omega_1, period doublings at 1.528 and 1.579): the
doubled orbits against the engine's own runs (2p-periodic with 2p impacts, halves apart),
against the brute-force sweep's period-2 samples, against the pitchfork's normal form
(mu - 1 = -2 (mu_p^2 - 1) at the same parameter), where the doubled branches end, a doubled
branch that rejoins the period-1 orbit, bad input, the CLI and the figure."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import vibroimpact as vi
from vibroimpact.cli import main, switched_path
from vibroimpact.continuation import (continuation_from_dict, load_continuation,
                                      run_continuation, switch_branch)
from vibroimpact.continuation import switch as sw
from vibroimpact.continuation.branch import trace
from vibroimpact.examples import path as example_path
from vibroimpact.modal import mode_shapes
from vibroimpact.scene import with_value
from vibroimpact.sweep import run_sweep, sweep_from_dict

PI2 = math.pi**2


@pytest.fixture(scope="module")
def branches():
    """The shipped period-1 branch and the doubled branches from its first two period
    doublings (1.528 going up, 1.579 going down)."""
    spec = load_continuation(example_path("continuation_omega"))
    p = run_continuation(spec)
    assert list(p.special_kind.values[:2]) == ["period_doubling"] * 2
    return spec, p, switch_branch(p), switch_branch(p, 1, spec=spec)


def state(ds, i):
    return np.concatenate([ds.eta.values[i], ds.eta_dot.values[i]])


def strobe(scene, x, periods):
    """The engine's brute-force run of ``periods`` forcing periods from x: (image, impacts)."""
    n = scene.beam.modes
    m = vi.stroboscopic_map(scene, x[:n], x[n:], periods=periods)
    return np.concatenate([m.eta, m.deta]), m.impact_times.size


def test_switched_orbits_are_doubled_not_the_period_one_orbit_twice(branches):
    """Every point of both doubled branches: the engine's run of 2 periods from its state comes
    back to it with 4 impacts (the period-1 orbit's 2, twice), the run of 1 period does not.
    Not the point where a branch ends at a grazing: a flight touches the stop there (its
    clearance is zero to rounding, test_where_the_doubled_branches_end), so whether a run
    from that state, periodic to the shooting tolerance, registers a fifth, grazing impact is
    decided by the last digits of the state."""
    spec, p, d0, d1 = branches
    base = spec.base
    for d, k in ((d0, 0), (d1, 1)):
        assert d.attrs["period"] == 2 and d.attrs["impacts_per_orbit"] == 4
        assert d.attrs["switched_at"] == float(p.special_omega.values[k])
        assert f"special[{k}], period_doubling at forcing.omega" in d.attrs["switched_from"]
        assert abs(float(d.omega_ratio[0]) - float(p.special_omega_ratio[k])) < 1e-5
        grazing_end = d.attrs["end_reason"].startswith("grazing")
        for i in range(d.sizes["point"] - (1 if grazing_end else 0)):
            scene = with_value(base, "forcing.omega", float(d.omega[i]))
            x = state(d, i)
            twice, impacts = strobe(scene, x, 2)
            once, _ = strobe(scene, x, 1)
            assert impacts == 4
            assert np.max(np.abs(twice - x)) <= 1e-9 * np.max(np.abs(x)), (k, i)
            assert np.max(np.abs(once - x)) >= 0.01, (k, i)


def test_doubled_orbits_are_what_the_upward_sweep_settles_on(branches):
    """Where the brute-force upward sweep settles on period 2 inside the window (1.532 on
    the first doubled branch, 1.572 and 1.576 on the second), shooting from the nearest point
    of the doubled branch gives a stable orbit whose two phase-0 displacements are the
    sweep's two stroboscopic values."""
    spec, _, d0, d1 = branches
    text = example_path("bifurcation_omega").read_text()
    data = tomllib.loads(text)
    data["sweep"].update(start=1.5 * PI2, stop=1.58 * PI2, num=21, stability=False,
                         continuation="up")
    sweep = run_sweep(sweep_from_dict(data, text=text, source="window.toml"))
    phi = mode_shapes(spec.base.obstacle.x, spec.base.beam.modes)
    checked = []
    for ratio, d in ((1.532, d0), (1.572, d1), (1.576, d1)):
        i = int(np.argmin(np.abs(sweep.omega_ratio.values - ratio)))
        assert int(sweep.orbit_period.values[i]) == 2, ratio
        samples = np.sort(sweep.strobe_w.values[i, -2:])
        assert samples[1] - samples[0] > 1e-3           # two values: period 2
        scene = with_value(spec.base, "forcing.omega", float(sweep.omega[i]))
        j = int(np.argmin(np.abs(d.omega_ratio.values - ratio)))
        orbit = vi.periodic_orbit(scene, period=2, guess=(d.eta.values[j], d.eta_dot.values[j]))
        assert orbit.converged and orbit.stable and orbit.impact_times.size == 4, ratio
        half, _ = strobe(scene, np.concatenate([orbit.eta, orbit.deta]), 1)
        found = np.sort([orbit.eta @ phi, half[:phi.size] @ phi])
        assert np.max(np.abs(found - samples)) <= 1e-5, ratio
        checked.append(ratio)
    assert checked == [1.532, 1.572, 1.576]


def test_the_doubled_multiplier_leaves_one_as_the_normal_form_says(branches):
    """At a period doubling the doubled orbit is born in a pitchfork of the 2-period map:
    its multiplier nearest +1 is 1 - 2 (mu_p^2 - 1) to leading order, mu_p the period-1
    orbit's multiplier nearest -1 at the same parameter (shot independently); the ratio tends
    to 1 as the parameter approaches the doubling, and the multiplier to +1."""
    spec, p, d0, _ = branches
    lam_star = d0.attrs["switched_at"]
    errors = []
    for i in range(4):
        lam = float(d0.omega[i])
        orbit = vi.periodic_orbit(with_value(spec.base, "forcing.omega", lam),
                                  guess=(p.special_eta.values[0], p.special_eta_dot.values[0]))
        mu_p = orbit.multipliers[np.argmin(np.abs(orbit.multipliers + 1.0))]
        mu = d0.multiplier_abs.values[i, 0] * np.exp(1j * d0.multiplier_arg.values[i, 0])
        assert abs(mu.imag) < 1e-12 and abs(mu_p.imag) < 1e-12
        errors.append((abs(lam - lam_star), abs(mu.real - 1.0),
                       abs((mu.real - 1.0) / (-2.0 * (mu_p.real**2 - 1.0)) - 1.0)))
    distance, gap, error = np.array(errors).T
    assert np.all(np.diff(distance) > 0) and np.all(np.diff(gap) > 0) and np.all(np.diff(error) > 0)
    assert gap[0] <= 1e-4 and error[0] <= 1e-3 and error[-1] <= 1e-2
    assert np.all(error / distance < 100.0)          # the error is O(lambda - lambda*)


def test_where_the_doubled_branches_end(branches):
    """From 1.528 the doubled orbit goes up, doubles again at 1.533 (the sweep's period 4 at
    1.536), folds at 1.538 and comes back down unstable until a flight grazes the stop at
    1.525: it does not reach the doubling at 1.579.  From 1.579 it goes down, stable, to a
    Neimark-Sacker point at 1.569 (the sweep's period-2 window ends there)."""
    _, _, d0, d1 = branches
    assert list(d0.special_kind.values) == ["period_doubling", "fold", "grazing"]
    pd, fold, graze = d0.special_omega_ratio.values
    assert 1.532 < pd < 1.534 and 1.537 < fold < 1.539 and 1.52 < graze < 1.527
    assert d0.attrs["end_reason"].startswith("grazing") and "clearance" in d0.attrs["end_reason"]
    assert abs(float(d0.min_clearance[-1])) <= 1e-9
    assert float(d0.omega_ratio.max()) < 1.539
    at_pd = int(d0.special_point[0])
    assert np.all(d0.stable.values[:at_pd] == 1) and np.all(d0.stable.values[at_pd + 1:] == 0)
    assert d1.special_kind.values[0] == "neimark_sacker"
    assert 1.568 < float(d1.special_omega_ratio[0]) < 1.570
    assert np.all(np.diff(d1.omega_ratio.values[:10]) < 0)
    assert np.all(d1.stable.values[d1.omega_ratio.values > float(d1.special_omega_ratio[0])] == 1)


def test_a_doubled_branch_followed_back_rejoins_at_the_doubling(branches):
    """The doubled branch followed from its first point towards the period-1 orbit passes
    through it at the doubling, where its two halves meet: that end is located there
    (the period-1 branch's doubling, 1e-9), labelled a period doubling, with the period-1
    orbit's state."""
    spec, p, _, _ = branches
    doubling = sw.Doubling(float(p.special_omega.values[0]), p.special_eta.values[0],
                           p.special_eta_dot.values[0], 0, "branch")
    system, z_star, phi = sw.doubled_system(spec, doubling)
    first = sw.first_point(system, z_star, phi, spec.step)
    first.t = -first.t
    branch = trace(system.spec, system, first)
    assert branch.end_reason.startswith("rejoined at forcing.omega")
    end = branch.specials[-1]
    assert end.kind == "period_doubling" and "halves meet" in end.detail
    assert abs(end.point.value - doubling.value) <= 1e-9 * doubling.value
    x = np.concatenate([end.point.orbit.eta, end.point.orbit.deta])
    x_p = np.concatenate([doubling.eta, doubling.deta])
    assert np.max(np.abs(x - x_p)) <= 1e-6 * np.max(np.abs(x_p))


def test_bad_switches_get_one_line_errors(branches):
    spec, p, d0, _ = branches
    table = {"parameter": "forcing.omega", "start": 15.79, "stop": 16.2, "period": 1}
    data = {"beam": {"modes": 2}, "continuation": {**table, "switch": "fold"}}
    cases = [(lambda: continuation_from_dict(data),
              r"^continuation\.switch = 'fold': unknown switch \(allowed: period_doubling\)$"),
             (lambda: continuation_from_dict({**data, "continuation": {**table, "switch": 2}}),
              r"^continuation\.switch = 2: must be a string"),
             (lambda: continuation_from_dict({**data, "continuation": {**table, "switch": ""}}),
              r"^continuation\.switch = '': unknown switch"),
             (lambda: switch_branch(p, 3), r"^special = 3: is a fold, not a period_doubling"),
             (lambda: switch_branch(p, 7), r"^special = 7: must be the index of a special"),
             (lambda: switch_branch(p, True), r"^special = True: must be the index"),
             (lambda: switch_branch(p.isel(special=slice(2, 5))),
              r"^switch: no period_doubling located on the branch \(its special points: "
              r"neimark_sacker, fold, neimark_sacker\)$"),
             (lambda: switch_branch(d0.assign_attrs(kind="bifurcation")),
              r"^switch: kind = 'bifurcation': a continuation branch"),
             (lambda: switch_branch(p.assign_coords(special_omega=p.special_omega + 0.05)),
              r"^switch: special\[0\] of continuation_omega\.toml: no multiplier .* is -1")]
    for call, message in cases:
        with pytest.raises(ValueError, match=message) as err:
            call()
        assert "\n" not in str(err.value) and "None" not in str(err.value)


def test_a_perturbation_that_falls_back_onto_the_period_one_orbit_is_refused(branches):
    """Perturbed along the parameter instead of the eigenvector of -1, the corrector lands
    on the period-1 orbit traversed twice (its halves equal) at every step size and sign:
    that is an error, not a doubled branch."""
    spec, p, _, _ = branches
    doubling = sw.Doubling(float(p.special_omega.values[0]), p.special_eta.values[0],
                           p.special_eta_dot.values[0], 0, "branch")
    system, z_star, phi = sw.doubled_system(spec, doubling)
    along = np.zeros_like(phi)
    along[-1] = 1.0
    with pytest.raises(ValueError, match=r"^switch: no doubled orbit found near forcing\.omega "
                                         r"= 15\.077751.*fell back onto the period-1 orbit "
                                         r"traversed twice$"):
        sw.first_point(system, z_star, along, 1e-3)


def test_cli_continue_with_switch_writes_both_branches(tmp_path, capsys):
    text = example_path("continuation_omega").read_text()
    good = tmp_path / "c.toml"
    good.write_text(text.replace("period = 1", "period = 1\nswitch = \"period_doubling\""))
    out = tmp_path / "b.nc"
    assert main(["continue", str(good), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    doubled = tmp_path / "b_period2.nc"
    assert switched_path(str(out), 1) == str(doubled)
    assert f"wrote {out}" in printed and f"wrote {doubled}" in printed
    assert "branch of period-2 orbits with 4 impacts" in printed
    ds = vi.open_results(doubled)
    assert ds.attrs["kind"] == "continuation" and ds.attrs["period"] == 2
    assert "special[0], period_doubling" in ds.attrs["switched_from"]
    assert 1.5276 < float(ds.omega_ratio[0]) < 1.5278
    # a branch without a period doubling: the branch is written, the switch fails in one line
    short = tmp_path / "s.toml"
    short.write_text(good.read_text().replace("stop = 17.765287921960844", "stop = 15.0"))
    out = tmp_path / "s.nc"
    assert main(["continue", str(short), "-o", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("vibroimpact: error: switch: no period_doubling located")
    assert err.count("\n") == 1 and out.exists() and not (tmp_path / "s_period2.nc").exists()


def test_figure_of_the_period_one_and_doubled_branches(branches, tmp_path):
    pytest.importorskip("matplotlib")
    from vibroimpact.plot import plot_dataset

    _, p, d0, d1 = branches
    plot_dataset(p, tmp_path / "p.png", dpi=50, over=[d0, d1])
    caption = (tmp_path / "p.txt").read_text()
    assert "period 1 and 2" in caption and "period doubling at Ω/ω₁ = 1.5331" in caption
    plot_dataset(d0, tmp_path / "d.png", dpi=50, over=[p])
    assert "period 2 and 1" not in (tmp_path / "d.txt").read_text()
    assert (tmp_path / "d.png").stat().st_size > 0
