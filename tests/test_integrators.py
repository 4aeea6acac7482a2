"""The generic integrators rk4 and dopri5: orders, tolerances, every impact law against the
exact method or closed forms, penalty contacts, sticking, energy audit, statuses."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vibroimpact import modal
from vibroimpact.engine import prepare, run
from vibroimpact.engine import INITIAL_IMPACT_CAPACITY
from vibroimpact.engine.integrators import run_integrator
from vibroimpact.kernels import status as st
from flight_call import flight_state_py
from vibroimpact.scene import scene_from_dict, with_value

W1 = math.pi**2
TIGHT = {"method": "dopri5", "rtol": 1e-11, "atol": 1e-13}


def make(method="dopri5", t_end=3.0, modes=4, beam=None, obstacle=None, forcing="default",
         initial=None, output=None, **solver):
    """A scene: the paper's forced beam (F = 72, x_f = x_i = 0.5, Omega = 1.63 pi^2) unless told."""
    data = {
        "beam": {"modes": modes, **(beam or {})},
        "obstacle": {"x": 0.5, **(obstacle or {})},
        "solver": {"t_end": t_end, "method": method, **solver},
    }
    if forcing == "default":
        data["forcing"] = {"amplitude": 72.0, "x": 0.5, "omega": 1.63 * W1}
    elif forcing:
        data["forcing"] = forcing
    if initial:
        data["initial"] = initial
    if output:
        data["output"] = output
    return scene_from_dict(data)


def integrate(scene, **kw):
    model = prepare(scene)
    return run_integrator(model, scene, scene.solver.t_end, **kw), model


def exact(scene, **kw):
    scene = with_value(scene, "solver.method", "exact")
    model = prepare(scene)
    return run(model, scene, scene.solver.t_end, **kw), model


def balance(result, model):
    """(E_final + stored - E_0 - W + lost + damped) / scale, as the dataset computes it."""
    e0 = model.energy(model.eta0[model.active], model.deta0[model.active])
    ef = modal.energy(result.eta, result.deta, modal.frequencies(model.n_modes))
    lost = result.energy_lost + result.energy_damped
    scale = max(e0, ef, abs(result.work_force), lost)
    return (ef + result.energy_stored - e0 - result.work_force + lost) / scale


# --- smooth flight: orders against closed forms ----------------------------------------------

def smooth_scene(method, **solver):
    """Forced, damped, far from the stop (w stays below 0.3): a pure flight interval."""
    return make(method, t_end=1.0, modes=3, beam={"damping": 0.05},
                forcing={"amplitude": 5.0, "x": 0.3, "omega": 7.0},
                initial={"displacement": [0.2, 0.05, 0.01], "velocity": [0.5]}, **solver)


def flight_reference(scene, t):
    model = prepare(scene, reduce=False)
    eta, deta = flight_state_py(t, 0.0, model.eta0, model.deta0, model.omega,
                                scene.beam.damping, model.modal_force, model.forcing_omega)
    return np.concatenate([eta, deta])


def state_error(result, ref):
    return np.max(np.abs(np.concatenate([result.eta, result.deta]) - ref))


def test_rk4_converges_at_order_four_on_smooth_flight():
    ref = flight_reference(smooth_scene("rk4", dt=0.002), 1.0)
    errs = []
    for dt in (0.002, 0.001):
        r, _ = integrate(smooth_scene("rk4", dt=dt))
        assert r.status == st.OK and r.impacts_total == 0
        assert r.t_reached == 1.0
        errs.append(state_error(r, ref))
    assert 12.0 < errs[0] / errs[1] < 20.0
    assert errs[1] < 1e-6


def scipy_flight(scene, t_end):
    model = prepare(scene, reduce=False)
    n = model.omega.size
    w2 = model.omega**2
    dec2 = 2.0 * model.decay
    b = model.modal_force
    om = model.forcing_omega

    def f(t, y):
        return np.concatenate([y[n:], -dec2 * y[n:] - w2 * y[:n] + b * math.sin(om * t)])

    sol = solve_ivp(f, (0.0, t_end), np.concatenate([model.eta0, model.deta0]),
                    method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


def test_dopri5_error_follows_rtol_against_dop853():
    ref = scipy_flight(smooth_scene("dopri5"), 1.0)
    scale = np.max(np.abs(ref))
    errs = {}
    for rtol in (1e-6, 1e-8, 1e-10):
        r, _ = integrate(smooth_scene("dopri5", rtol=rtol, atol=1e-14))
        assert r.status == st.OK and r.t_reached == 1.0 and r.rejected_steps >= 0
        errs[rtol] = state_error(r, ref)
    assert errs[1e-8] < 10 * 1e-8 * scale
    assert errs[1e-10] < errs[1e-8] < errs[1e-6]
    # max_step caps the step: at least t_end / max_step steps, and no less accurate
    capped, _ = integrate(smooth_scene("dopri5", rtol=1e-6, atol=1e-14, max_step=1e-3))
    assert capped.steps >= 1000
    assert state_error(capped, ref) < errs[1e-6]
    # closed form agrees with the DOP853 reference (the reference itself is right)
    assert np.max(np.abs(flight_reference(smooth_scene("dopri5"), 1.0) - ref)) < 1e-10 * scale


def test_dense_output_samples_match_closed_form():
    times = np.linspace(0.0, 1.0, 37)
    scene = smooth_scene("dopri5", rtol=1e-10, atol=1e-13)
    r, model = integrate(scene, sample_times=times)
    assert r.samples.shape == (times.size, 2 * model.active.size)
    for k in (0, 5, 17, 36):
        ref = flight_reference(scene, times[k])
        cols = np.r_[model.active, model.n_modes + model.active]
        assert np.max(np.abs(r.samples[k] - ref[cols])) < 1e-8


# --- impulse and collocation laws against the exact method ------------------------------------

@pytest.mark.parametrize("restitution", [0.8, 1.0])
def test_impulse_law_matches_exact(restitution):
    ref, _ = exact(make(obstacle={"restitution": restitution}))
    assert ref.impacts.shape[0] >= 10
    r, _ = integrate(make(obstacle={"restitution": restitution}, **TIGHT))
    assert r.status == st.OK
    assert r.impacts.shape[0] == ref.impacts.shape[0]
    np.testing.assert_allclose(r.impacts[:, 0], ref.impacts[:, 0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(r.impacts[:, 1:3], ref.impacts[:, 1:3], rtol=0, atol=1e-5)
    np.testing.assert_allclose(r.impacts[:, 3:6], ref.impacts[:, 3:6], rtol=1e-6, atol=1e-6)
    loss = r.impacts[:, 3] - r.impacts[:, 4]
    assert np.allclose(loss, (1 - restitution**2) * r.impacts[:, 1]**2 / (2 * 4.0), atol=1e-10)
    assert np.all(r.impacts[:, 6:] == 0.0)
    rk, _ = integrate(make("rk4", obstacle={"restitution": restitution}, dt=2e-4))
    assert rk.status == st.OK and rk.rejected_steps == 0
    assert rk.impacts.shape[0] == ref.impacts.shape[0]
    np.testing.assert_allclose(rk.impacts[:, 0], ref.impacts[:, 0], rtol=0, atol=1e-6)
    assert math.isinf(r.grazing_margin) and r.graze_iterations == 0
    assert r.min_impact_velocity == pytest.approx(ref.min_impact_velocity, abs=1e-5)


def test_collocation_law_matches_exact():
    ob = {"law": "collocation", "restitution": 0.8, "points": [0.2, 0.3, 0.7]}
    ref, _ = exact(make(obstacle=ob))
    assert ref.impacts.shape[0] >= 10
    for solver in (TIGHT, {"method": "rk4", "dt": 1e-4}):
        r, _ = integrate(make(obstacle=ob, **solver))
        assert r.status == st.OK
        assert r.impacts.shape[0] == ref.impacts.shape[0]
        tol = 1e-7 if solver["method"] == "dopri5" else 1e-6
        np.testing.assert_allclose(r.impacts[:, 0], ref.impacts[:, 0], rtol=0, atol=tol)
        # collocation changes the energy at impacts: the records carry it
        change = ref.impacts[:, 4] - ref.impacts[:, 3]
        np.testing.assert_allclose(r.impacts[:, 4] - r.impacts[:, 3], change,
                                   atol=(1e-8 if solver["method"] == "dopri5" else 1e-5)
                                   * np.max(np.abs(change)))


def test_buffer_growth_t_record_and_resume():
    free = dict(forcing=None, initial={"displacement": [-1.01]}, obstacle={"restitution": 1.0})
    scene = make(t_end=200.0, rtol=1e-9, atol=1e-12, **free)
    r, _ = integrate(scene)
    ref, _ = exact(scene)
    assert r.status == st.OK and r.impacts.shape[0] > INITIAL_IMPACT_CAPACITY
    assert r.impacts_total == ref.impacts_total == r.impacts.shape[0]
    assert np.all(np.diff(r.impacts[:, 0]) > 0.0)
    e0 = r.impacts[0, 3]
    assert np.max(np.abs(r.impacts[:, 4] - e0)) < 1e-6 * e0     # R = 1: energy kept
    late, _ = integrate(scene, t_record=130.0)
    assert late.impacts_total == r.impacts_total
    assert late.impacts.shape[0] == np.count_nonzero(r.impacts[:, 0] >= 130.0)
    # a run split at t = 100 and resumed from its state gives the same impacts
    model = prepare(scene)
    a = run_integrator(model, scene, 100.0)
    b = run_integrator(model, scene, 200.0, eta=a.eta, deta=a.deta, t_start=a.t_reached)
    joined = np.concatenate([a.impacts[:, 0], b.impacts[:, 0]])
    assert joined.size == r.impacts.shape[0]
    np.testing.assert_allclose(joined, r.impacts[:, 0], atol=1e-6)


# --- penalty contact ---------------------------------------------------------------------------

def penalty_scene(method="dopri5", t_end=1.0, stiffness=1e6, exponent=1.0, damping=0.0, **solver):
    solver = solver or {"rtol": 1e-10, "atol": 1e-12}
    return make(method, t_end=t_end, forcing=None, initial={"displacement": [-1.01]},
                obstacle={"law": "penalty", "stiffness": stiffness, "exponent": exponent,
                          "contact_damping": damping}, **solver)


@pytest.mark.parametrize("stiffness", [1e4, 1e6, 1e12])
def test_linear_penalty_conserves_energy_across_contacts(stiffness):
    r, model = integrate(penalty_scene(stiffness=stiffness))
    assert r.status == st.OK
    im = r.impacts
    assert im.shape[0] >= 2 and r.impacts_total == im.shape[0]
    np.testing.assert_allclose(im[:, 4], im[:, 3], rtol=1e-7)
    assert np.all(im[:, 1] > 0.0) and np.all(im[:, 2] < 0.0)      # in, then out
    assert np.all(im[:, 6] > 0.0) and np.all(im[:, 7] > 0.0)
    assert np.all(im[:, 5] < 0.0)          # the stop pushes the beam back (impulse-law sign)
    half_period = math.pi / math.sqrt(stiffness * model.unit_velocity)
    ratio = im[:, 6] / half_period
    assert np.all((ratio > 0.5) & (ratio < 1.5))
    if stiffness >= 1e6:
        assert np.all(np.abs(ratio - 1.0) < 0.05)
    if stiffness >= 1e12:
        # a very stiff spring is an elastic impact: duration pi/sqrt(K U), impulse 2 v/U
        assert np.all(np.abs(ratio - 1.0) < 1e-3)
        np.testing.assert_allclose(im[:, 2], -im[:, 1], rtol=1e-6)
        np.testing.assert_allclose(im[:, 5], -2 * im[:, 1] / model.unit_velocity, rtol=1e-4)
    assert abs(balance(r, model)) < 1e-7


def test_penalty_records_match_the_first_contact_closed_form():
    """Before the first contact the beam is in free flight: the entry time is the free
    vibration's first crossing (Eq. 29); rk4 and dopri5 agree on every contact record, and
    so does the exact penalty phase (linear contact in closed form)."""
    r, _ = integrate(penalty_scene(stiffness=1e6))
    t_first = (math.pi - math.acos(1 / 1.01)) / W1
    assert abs(r.impacts[0, 0] - t_first) < 1e-8
    rk, _ = integrate(penalty_scene("rk4", stiffness=1e6, dt=1e-5))
    assert rk.status == st.OK and rk.impacts.shape[0] == r.impacts.shape[0]
    np.testing.assert_allclose(rk.impacts[:, [0, 6]], r.impacts[:, [0, 6]], atol=1e-8)
    np.testing.assert_allclose(rk.impacts[:, 3:5], r.impacts[:, 3:5], rtol=1e-7)
    ref, _ = exact(penalty_scene(stiffness=1e6))
    assert ref.status == st.OK and ref.impacts.shape == r.impacts.shape
    np.testing.assert_allclose(r.impacts, ref.impacts, rtol=1e-6, atol=1e-8)


def test_hertz_contact_conserves_energy():
    r, model = integrate(penalty_scene(exponent=1.5))
    lin, _ = integrate(penalty_scene(exponent=1.0))
    assert r.status == st.OK and r.impacts.shape[0] >= 2
    np.testing.assert_allclose(r.impacts[:, 4], r.impacts[:, 3], rtol=1e-7)
    # a softer law near d = 0 (d^1.5 < d for d < 1): longer, deeper contacts than linear
    assert r.impacts[0, 6] > lin.impacts[0, 6] and r.impacts[0, 7] > lin.impacts[0, 7]
    assert abs(balance(r, model)) < 1e-7


def test_hunt_crossley_loses_energy_and_the_audit_balances():
    r, model = integrate(penalty_scene(exponent=1.5, damping=0.5))
    assert r.status == st.OK and r.impacts.shape[0] >= 2
    assert np.all(r.impacts[:, 4] < r.impacts[:, 3] - 1e-3)
    assert r.energy_lost == pytest.approx(r.impacts[0, 3] - r.impacts[-1, 4], rel=1e-6)
    assert abs(balance(r, model)) < 1e-7
    # forced and damped: work of the force and damping are integrated too
    scene = make(t_end=2.0, beam={"damping": 0.02}, rtol=1e-10, atol=1e-12,
                 obstacle={"law": "penalty", "stiffness": 1e6, "exponent": 1.5,
                           "contact_damping": 0.5})
    r, model = integrate(scene)
    assert r.status == st.OK and r.impacts.shape[0] >= 3
    assert r.work_force > 0.0 and r.energy_damped > 0.0 and r.energy_lost > 0.0
    assert abs(balance(r, model)) < 1e-7
    off, _ = integrate(scene, energy_audit=False)
    assert math.isnan(off.work_force) and math.isnan(off.energy_damped)
    np.testing.assert_array_equal(off.impacts, r.impacts)       # same steps with or without


def test_run_ending_inside_a_contact_reports_the_stored_energy():
    r, model = integrate(penalty_scene(stiffness=1e6))
    t_mid = r.impacts[0, 0] + 0.5 * r.impacts[0, 6]
    cut, _ = integrate(penalty_scene(stiffness=1e6, t_end=t_mid, rtol=1e-10, atol=1e-12))
    assert cut.status == st.OK and cut.t_reached == t_mid
    assert cut.impacts.shape[0] == 1 and cut.energy_stored > 0.0
    assert abs(balance(cut, model)) < 1e-7


# --- sticking ----------------------------------------------------------------------------------

def push_scene(method="dopri5", restitution=0.0, **solver):
    """A slow, large push (F = 150, Omega = 1): the beam is pressed onto the stop and held."""
    return make(method, t_end=6.0, forcing={"amplitude": 150.0, "x": 0.5, "omega": 1.0},
                obstacle={"restitution": restitution}, **solver)


@pytest.mark.parametrize("restitution", [0.0, 0.8])
def test_sticking_under_a_steady_push(restitution):
    times = np.linspace(0.0, 6.0, 601)
    ref, _ = exact(push_scene(restitution=restitution))        # closed-form held phase
    assert ref.status == st.OK and ref.sticks.shape[0] >= 1
    found = []
    for solver in ({"rtol": 1e-10, "atol": 1e-12}, {"method": "rk4", "dt": 1e-4}):
        r, model = integrate(push_scene(restitution=restitution, **solver), sample_times=times)
        assert r.status == st.OK
        assert r.sticks.shape[0] >= 1
        np.testing.assert_allclose(r.sticks[:, :2], ref.sticks[:, :2], atol=1e-4)
        assert np.all(r.sticks[:, 2] > 0.0)                 # held by a pushing force
        assert np.all(np.abs(r.sticks[:, 3]) < 1e-6 * r.sticks[:, 2].max())   # released at 0
        w = r.samples[:, :model.active.size] @ model.phi_impact
        assert r.samples.shape[0] == times.size and np.max(w) <= 1.0 + 1e-9
        held = (times > r.sticks[0, 0] + 1e-3) & (times < r.sticks[0, 1] - 1e-3)
        assert np.all(np.abs(w[held] - 1.0) < 1e-9)          # on the stop while held
        assert abs(balance(r, model)) < 1e-6
        found.append(r.sticks[:, :2])
    np.testing.assert_allclose(found[0], found[1], atol=1e-4)


# --- statuses ----------------------------------------------------------------------------------

def test_max_steps_stops_quickly():
    for solver in ({"rtol": 1e-9}, {"method": "rk4", "dt": 1e-4}):
        r, _ = integrate(make(t_end=1e4, max_steps=500, **solver))
        assert r.status == st.MAX_STEPS
        assert r.steps + r.rejected_steps <= 500
        assert 0.0 < r.t_reached < 1.0


def test_max_impacts_status():
    r, _ = integrate(make(max_impacts=3, rtol=1e-9))
    assert r.status == st.MAX_IMPACTS and r.impacts_total == 3 and r.impacts.shape[0] == 3
    p, _ = integrate(penalty_scene(t_end=5.0, max_impacts=2, rtol=1e-9, atol=1e-12))
    assert p.status == st.MAX_IMPACTS and p.impacts.shape[0] == 2


def test_nonfinite_state_is_a_status():
    huge = make("rk4", t_end=1.0, dt=1e-3, forcing=None,
                initial={"modal_velocity": [1e300, 0.0, 1e300, 0.0]})
    r, _ = integrate(huge)
    assert r.status == st.NONFINITE
