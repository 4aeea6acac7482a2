"""Tests for the scene layer: every validation rule, round trips, dotted paths, file errors.

Each rule test asserts that the message names the dotted field (and the suggestion where
one is expected), because that is what users of a scene file need to fix it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vibroimpact import scene as sc
from vibroimpact.scene import (
    LAWS,
    METHODS,
    Beam,
    Forcing,
    Initial,
    Obstacle,
    Scene,
    Solver,
    flatten_scene,
    initial_penetration,
    load_scene,
    scene_from_dict,
    scene_to_dict,
    scene_to_toml,
    valid_paths,
    with_value,
)

PAPER_FREE_TOML = """\
[beam]
modes = 4

[obstacle]
x = 0.5

[initial]
displacement = [-1.01]
"""

DESIGN_EXAMPLE_TOML = """\
[beam]
modes = 4
boundary = "pinned-pinned"
damping = 0.0

[obstacle]
x = 0.5
law = "impulse"
restitution = 1.0
points = [0.2, 0.3, 0.7]
stiffness = 1e12

[forcing]
amplitude = 72.0
x = 0.5
omega = 9.869604401089358

[initial]
displacement = [-1.01]
velocity = []

[solver]
method = "exact"
t_end = 10.0
"""


def colloc(points, modes=4, x=0.5, **obstacle):
    """A collocation scene dict with the given points."""
    return {"beam": {"modes": modes},
            "obstacle": {"x": x, "law": "collocation", "points": points, **obstacle}}


def raises(*parts: str):
    """``pytest.raises(ValueError)`` whose message must contain every part, in order."""
    return pytest.raises(ValueError, match=".*".join(re.escape(p) for p in parts))


def write(tmp_path, text, name="scene.toml"):
    """Write ``text`` to a scene file and return its path."""
    path = tmp_path / name
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- defaults and loading


def test_constants_are_the_contract():
    assert LAWS == ("impulse", "collocation", "penalty")
    assert METHODS == ("exact", "rk4", "dopri5", "scan")


def test_defaults_match_design():
    s = Scene()
    assert s.beam == Beam(modes=4, boundary="pinned-pinned", damping=0.0)
    assert s.obstacle == Obstacle(x=0.5, law="impulse", restitution=1.0, points=(), stiffness=1e12)
    assert s.forcing == Forcing(amplitude=0.0, x=0.5, omega=0.0)
    assert s.initial == Initial((), (), None, None)
    assert s.solver == Solver("exact", 10.0, 1_000_000, 100_000_000, 1e-12, 1e-15, 1e-9)
    assert s.output.sample_dt is None


def test_empty_file_and_dict_give_defaults(tmp_path):
    assert load_scene(write(tmp_path, "")) == Scene()
    assert scene_from_dict({}) == Scene()
    assert scene_from_dict({"forcing": {}}) == Scene()


def test_partial_table_keeps_other_defaults():
    s = scene_from_dict({"forcing": {"amplitude": 72}})
    assert s.forcing == Forcing(amplitude=72.0)
    assert s.beam == Beam()


def test_paper_free_vibration_scene_loads(tmp_path):
    s = load_scene(write(tmp_path, PAPER_FREE_TOML))
    assert s.beam.modes == 4 and s.obstacle.x == 0.5
    assert s.initial.displacement == (-1.01,)
    assert initial_penetration(s) == pytest.approx(-2.01, abs=1e-15)


def test_design_example_loads_and_ignores_points_for_impulse(tmp_path):
    s = load_scene(str(write(tmp_path, DESIGN_EXAMPLE_TOML)))
    assert s.forcing == Forcing(amplitude=72.0, x=0.5, omega=math.pi**2)
    assert s.obstacle.points == (0.2, 0.3, 0.7) and s.obstacle.law == "impulse"


def test_scenes_are_frozen_and_hashable():
    s = Scene()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.beam.modes = 3  # type: ignore[misc]
    assert hash(s) == hash(Scene())


# --------------------------------------------------------------------------- file errors


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(ValueError, match=f"^{re.escape(str(path))}: .*not found"):
        load_scene(path)


def test_directory_is_not_a_scene_file(tmp_path):
    with pytest.raises(ValueError, match=f"^{re.escape(str(tmp_path))}: "):
        load_scene(tmp_path)


def test_malformed_toml_reports_parser_message(tmp_path):
    path = write(tmp_path, "[beam]\nmodes = = 4\n", "bad.toml")
    with pytest.raises(ValueError, match=f"^{re.escape(str(path))}: invalid TOML: .*line 2"):
        load_scene(path)


def test_validation_error_in_file_starts_with_file_name(tmp_path):
    path = write(tmp_path, "[beam]\nmodes = 0\n")
    with pytest.raises(ValueError, match=f"^{re.escape(str(path))}: beam\\.modes = 0: "):
        load_scene(path)


def test_source_prefix_only_when_given():
    with pytest.raises(ValueError, match=r"^beam\.modes = 0"):
        scene_from_dict({"beam": {"modes": 0}})
    with pytest.raises(ValueError, match=r"^cfg: beam\.modes = 0"):
        scene_from_dict({"beam": {"modes": 0}}, source="cfg")


# --------------------------------------------------------------------------- tables and keys


def test_unknown_table_suggests():
    with raises("beem: unknown table", "did you mean 'beam'?",
                "allowed: beam, obstacle, forcing, initial, solver, output"):
        scene_from_dict({"beem": {"modes": 4}})


def test_unknown_table_without_close_match():
    with raises("zzz: unknown table (allowed: beam"):
        scene_from_dict({"zzz": {}})


def test_unknown_key_suggests():
    with raises("beam.mode: unknown key; did you mean 'modes'? "
                "(allowed: modes, boundary, damping)"):
        scene_from_dict({"beam": {"mode": 4}})


def test_unknown_key_in_toml_file(tmp_path):
    with raises("forcing.omga: unknown key; did you mean 'omega'?"):
        load_scene(write(tmp_path, "[forcing]\nomga = 3.0\n"))


def test_table_that_is_not_a_table(tmp_path):
    with raises("beam = 3: must be a table"):
        load_scene(write(tmp_path, "beam = 3\n"))


def test_top_level_must_be_a_mapping():
    with raises("must be a table of tables"):
        scene_from_dict([1, 2])  # type: ignore[arg-type]


def test_scene_fields_must_be_table_objects():
    with raises("beam = 3: must be a Beam"):
        Scene(beam=3)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- single-field rules

BAD_VALUES = [
    # (dotted path, bad value, message parts)
    ("beam.modes", 0, ["beam.modes = 0: must be an integer >= 1"]),
    ("beam.modes", -3, ["beam.modes = -3: must be an integer >= 1"]),
    ("beam.modes", 4.5, ["beam.modes = 4.5: must be an integer"]),
    ("beam.modes", 4.0, ["beam.modes = 4.0: must be an integer"]),
    ("beam.modes", "4", ["beam.modes = '4': must be an integer"]),
    ("beam.modes", 2_001, ["beam.modes = 2001: must be an integer <= 2000", "cost"]),
    ("beam.boundary", "clamped", ["beam.boundary = 'clamped': unknown boundary",
                                  "allowed: pinned-pinned"]),
    ("beam.boundary", "pinned", ["did you mean 'pinned-pinned'?"]),
    ("beam.boundary", 1, ["beam.boundary = 1: must be a string"]),
    ("beam.damping", 1.0, ["beam.damping = 1.0: must be a number in [0, 1)"]),
    ("beam.damping", -0.1, ["beam.damping = -0.1: must be a number in [0, 1)"]),
    ("obstacle.x", 0.0, ["obstacle.x = 0.0: must be a number in (0, 1)"]),
    ("obstacle.x", 1, ["obstacle.x = 1: must be a number in (0, 1)"]),
    ("obstacle.restitution", 1.5, ["obstacle.restitution = 1.5: must be a number in [0, 1]"]),
    ("obstacle.restitution", -0.5, ["obstacle.restitution = -0.5: must be a number in [0, 1]"]),
    ("obstacle.stiffness", 0.0, ["obstacle.stiffness = 0.0: must be a number in (0, 1e+18]"]),
    ("obstacle.stiffness", -1e6, ["obstacle.stiffness = -1000000.0: must be a number in (0,"]),
    ("obstacle.stiffness", 1e19, ["obstacle.stiffness = 1e+19: must be a number in (0, 1e+18]"]),
    ("obstacle.exponent", 0.5, ["obstacle.exponent = 0.5: must be a number in [1, 4]"]),
    ("obstacle.contact_damping", -1.0, ["obstacle.contact_damping = -1.0: must be a finite number >= 0"]),
    ("solver.dt", 0.0, ["solver.dt = 0.0: must be a finite number > 0"]),
    ("solver.rtol", 1e-16, ["solver.rtol = 1e-16: must be a number in [1e-15, 1)"]),
    ("solver.atol", -1.0, ["solver.atol = -1.0: must be a finite number > 0"]),
    ("solver.max_step", math.inf, ["solver.max_step = inf: must be a finite number > 0"]),
    ("obstacle.points", [0.2, math.nan], ["obstacle.points[1] = nan: must be a finite number"]),
    ("obstacle.points", 0.2, ["obstacle.points = 0.2: must be a list of numbers"]),
    ("obstacle.law", "impluse", ["obstacle.law = 'impluse': unknown law; did you mean 'impulse'?",
                                 "(allowed: impulse, collocation, penalty)"]),
    ("obstacle.law", "hertz", ["obstacle.law = 'hertz': unknown law (allowed:"]),
    ("forcing.amplitude", math.inf, ["forcing.amplitude = inf: must be a finite number"]),
    ("forcing.amplitude", "big", ["forcing.amplitude = 'big': must be a finite number"]),
    ("forcing.x", 1.2, ["forcing.x = 1.2: must be a number in (0, 1)"]),
    ("forcing.omega", -1.0, ["forcing.omega = -1.0: must be a finite number >= 0"]),
    ("forcing.omega", "fast", ["forcing.omega = 'fast': must be a finite number >= 0"]),
    ("forcing.omega", None, ["forcing.omega is not set: must be a finite number"]),
    ("initial.displacement", [0.1, "a"], ["initial.displacement[1] = 'a': must be a finite"]),
    ("initial.displacement", "0.1", ["initial.displacement = '0.1': must be a list of numbers"]),
    ("initial.velocity", [math.inf], ["initial.velocity[0] = inf: must be a finite number"]),
    ("initial.velocity", np.zeros((2, 2)), ["initial.velocity = ", "must be a flat list"]),
    ("initial.modal_velocity", [0, 0, -math.inf, 0], ["initial.modal_velocity[2] = -inf"]),
    ("solver.method", "dopri", ["solver.method = 'dopri': unknown method; did you mean 'dopri5'?",
                                "(allowed: exact, rk4, dopri5, scan)"]),
    ("solver.t_end", 0.0, ["solver.t_end = 0.0: must be a finite number > 0"]),
    ("solver.t_end", math.inf, ["solver.t_end = inf: must be a finite number > 0"]),
    ("solver.max_impacts", 0, ["solver.max_impacts = 0: must be an integer >= 1"]),
    ("solver.max_impacts", 1e6, ["solver.max_impacts = 1000000.0: must be an integer >= 1"]),
    ("solver.max_steps", -1, ["solver.max_steps = -1: must be an integer >= 1"]),
    ("solver.penetration_tol", 0.0,
     ["solver.penetration_tol = 0.0: must be a number in (0, 0.001)"]),
    ("solver.penetration_tol", 1e-3, ["solver.penetration_tol = 0.001: must be a number in (0, "]),
    ("solver.time_rtol", 1e-17, ["solver.time_rtol = 1e-17: must be a number in [1e-16, 0.001]"]),
    ("solver.time_rtol", 2e-3, ["solver.time_rtol = 0.002: must be a number in [1e-16, 0.001]"]),
    ("solver.chatter_velocity_tol", 0.0,
     ["solver.chatter_velocity_tol = 0.0: must be a number in (0, 1)"]),
    ("solver.chatter_velocity_tol", 1.0,
     ["solver.chatter_velocity_tol = 1.0: must be a number in (0, 1)"]),
    ("output.sample_dt", 0.0, ["output.sample_dt = 0.0: must be a finite number > 0"]),
    ("output.sample_dt", math.nan, ["output.sample_dt = nan: must be a finite number > 0"]),
]


@pytest.mark.parametrize("path, value, parts", BAD_VALUES,
                         ids=[f"{p}={v!r}" for p, v, _ in BAD_VALUES])
def test_bad_value_is_rejected_with_field_name(path, value, parts):
    with raises(*parts) as info:
        with_value(Scene(), path, value)
    assert "\n" not in str(info.value)  # one-line messages


@pytest.mark.parametrize("path, value, parts", BAD_VALUES[:4])
def test_bad_value_rejected_by_table_constructor_too(path, value, parts):
    table, key = path.split(".")
    cls = type(getattr(Scene(), table))
    with raises(*parts):
        cls(**{key: value})


def test_bad_value_in_file(tmp_path):
    with raises("forcing.omega = 'fast': must be a finite number >= 0"):
        load_scene(write(tmp_path, '[forcing]\nomega = "fast"\n'))


BOOL_FIELDS = ["beam.modes", "beam.damping", "obstacle.x", "obstacle.restitution",
               "obstacle.stiffness", "forcing.amplitude", "forcing.omega", "solver.t_end",
               "solver.max_impacts", "solver.max_steps", "output.sample_dt"]


@pytest.mark.parametrize("path", BOOL_FIELDS)
@pytest.mark.parametrize("flag", [True, False, np.bool_(True)])
def test_bool_is_never_a_number(path, flag):
    with raises(f"{path} = {bool(flag)!r}: must be"):
        with_value(Scene(), path, flag)


def test_bool_rejected_inside_lists_and_in_toml(tmp_path):
    with raises("initial.displacement[0] = True", "booleans are not numbers"):
        Initial(displacement=[True])
    with raises("forcing.amplitude = True"):
        load_scene(write(tmp_path, "[forcing]\namplitude = true\n"))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("path", ["beam.damping", "obstacle.x", "obstacle.restitution",
                                  "obstacle.stiffness", "forcing.amplitude", "forcing.x",
                                  "forcing.omega", "solver.t_end", "solver.penetration_tol",
                                  "solver.time_rtol", "solver.chatter_velocity_tol"])
def test_non_finite_rejected_everywhere(path, bad):
    with raises(f"{path} = {bad!r}: must be"):
        with_value(Scene(), path, bad)


def test_non_finite_in_toml_file(tmp_path):
    with raises("forcing.amplitude = nan"):
        load_scene(write(tmp_path, "[forcing]\namplitude = nan\n"))


def test_accepted_edge_values():
    s = Scene(beam=Beam(modes=2_000, damping=0.999), obstacle=Obstacle(restitution=0),
              solver=Solver(time_rtol=1e-16, penetration_tol=9.9e-4, max_impacts=1),
              forcing=Forcing(amplitude=-5, omega=0))
    assert s.beam.modes == 2_000 and s.obstacle.restitution == 0.0
    assert with_value(Scene(), "solver.time_rtol", 1e-3).solver.time_rtol == 1e-3


def test_numpy_scalars_are_cleaned():
    b = Beam(modes=np.int64(3), damping=np.float32(0.25))
    assert type(b.modes) is int and b.modes == 3
    assert type(b.damping) is float and b.damping == 0.25


# --------------------------------------------------------------------------- laws and methods


def test_penalty_with_rk4_and_scan_with_a_step_build():
    s = scene_from_dict({"obstacle": {"law": "penalty", "stiffness": 1e8},
                         "solver": {"method": "rk4", "dt": 1e-5}})
    assert s.obstacle.law == "penalty" and s.solver.method == "rk4"
    assert Solver(method="scan", dt=0.1).method == "scan"


# --------------------------------------------------------------------------- initial state


def test_tuple_conversion():
    init = Initial(displacement=[1, 2.5], velocity=np.array([0.0, -1.0]))
    assert init.displacement == (1.0, 2.5) and isinstance(init.displacement, tuple)
    assert all(type(v) is float for v in init.displacement + init.velocity)
    assert init.velocity == (0.0, -1.0)
    assert Initial(modal_velocity=[0, 0, 0, 1]).modal_velocity == (0.0, 0.0, 0.0, 1.0)
    assert Obstacle(points=[0.25]).points == (0.25,)


@pytest.mark.parametrize("kind", ["displacement", "velocity"])
def test_modal_and_series_cannot_be_combined(kind):
    with raises(f"initial.{kind} and initial.modal_{kind} cannot be combined"):
        Initial(**{kind: [0.1], f"modal_{kind}": [0.0] * 4})


def test_modal_displacement_with_series_velocity_is_fine():
    s = scene_from_dict({"initial": {"modal_displacement": [0, 0, 0, 0], "velocity": [1.0]}})
    assert s.initial.modal_displacement == (0.0,) * 4


@pytest.mark.parametrize("kind", ["modal_displacement", "modal_velocity"])
def test_modal_length_must_equal_modes(kind):
    with raises(f"initial.{kind} = [0.0, 0.0]: must have exactly beam.modes = 4 values (got 2)"):
        scene_from_dict({"initial": {kind: [0.0, 0.0]}})
    assert scene_from_dict({"beam": {"modes": 2}, "initial": {kind: [0.0, 0.0]}})


def test_series_of_any_length_is_fine():
    s = scene_from_dict({"beam": {"modes": 2}, "initial": {"displacement": [0.0] * 7,
                                                          "velocity": [1.0] * 9}})
    assert len(s.initial.velocity) == 9


# --------------------------------------------------------------------------- penetration


def test_penetrating_series_is_rejected():
    with raises("initial.displacement: w(x_i=0.5, 0) = 1.2 penetrates the stop",
                "(w must be <= 1 at t = 0)"):
        scene_from_dict({"initial": {"displacement": [1.2]}})


def test_penetrating_modal_state_names_modal_field():
    with raises("initial.modal_displacement: w(x_i=0.5, 0) = ", "penetrates the stop"):
        scene_from_dict({"initial": {"modal_displacement": [0.8, 0, 0, 0]}})


def test_penetration_uses_the_stop_position():
    # sin(pi/6) = 1/2: 1.9 at x_i = 1/6 gives w = 0.95, allowed; at 0.5 it would penetrate.
    s = scene_from_dict({"obstacle": {"x": 1 / 6}, "initial": {"displacement": [1.9]}})
    assert initial_penetration(s) == pytest.approx(-0.05)
    with raises("initial.displacement: w(x_i=0.5, 0) = 1.9"):
        with_value(s, "obstacle.x", 0.5)


def test_penetration_sums_the_series():
    # w(0.5) = a1 - a3 + a5 - ...; here 0.5 - (-0.3) = 0.8
    s = scene_from_dict({"initial": {"displacement": [0.5, 7.0, -0.3, 7.0]}})
    assert initial_penetration(s) == pytest.approx(-0.2)


def test_modal_penetration_value():
    eta = [0.1, 0.2, 0.3, 0.0]
    s = scene_from_dict({"initial": {"modal_displacement": eta}})
    w = math.sqrt(2) * (0.1 - 0.3)
    assert initial_penetration(s) == pytest.approx(w - 1.0)


def test_touching_the_stop_is_allowed():
    assert initial_penetration(scene_from_dict({"initial": {"displacement": [1.0]}})) == 0.0
    assert scene_from_dict({"initial": {"displacement": [1.0 + 1e-13]}})
    with raises("penetrates"):
        scene_from_dict({"initial": {"displacement": [1.0 + 1e-11]}})


def test_penetration_at_rest_is_minus_one():
    assert initial_penetration(Scene()) == -1.0


# --------------------------------------------------------------------------- collocation


def test_valid_collocation_scene():
    s = scene_from_dict(colloc([0.2, 0.3, 0.7]))
    assert s.obstacle.points == (0.2, 0.3, 0.7)


def test_collocation_point_count():
    with raises("obstacle.points = [0.2, 0.3]: collocation with beam.modes = 4",
                "exactly 3 points", "got 2"):
        scene_from_dict(colloc([0.2, 0.3]))


def test_collocation_with_one_mode_needs_no_points():
    assert scene_from_dict(colloc([], modes=1)).obstacle.points == ()
    with raises("obstacle.points = [0.3]: collocation with beam.modes = 1 needs no points"):
        scene_from_dict(colloc([0.3], modes=1))


@pytest.mark.parametrize("bad", [0.0, 1.0, 1.5, -0.2])
def test_collocation_points_strictly_inside(bad):
    with raises(f"obstacle.points[1] = {bad!r}: must be a number in (0, 1)"):
        scene_from_dict(colloc([0.2, bad, 0.7]))


@pytest.mark.parametrize("gap", [0.0, 5e-13])
def test_collocation_points_distinct(gap):
    with raises("obstacle.points = ", "points[0] = 0.3 and points[2] = ", "coincide"):
        scene_from_dict(colloc([0.3, 0.7, 0.3 + gap]))


@pytest.mark.parametrize("offset", [0.0, 1e-13])
def test_collocation_point_not_at_stop(offset):
    with raises("obstacle.points[1] = ", "coincides with obstacle.x = 0.5"):
        scene_from_dict(colloc([0.2, 0.5 + offset, 0.7]))


def test_collocation_matrix_ill_conditioned():
    # a point next to the pinned end: its row is ~1e-13, so cond(Phi) ~ 1e13
    with raises("obstacle.points = [1e-13, 0.3]", "singular or ill-conditioned",
                "condition number"):
        scene_from_dict(colloc([1e-13, 0.3], modes=3))


def test_collocation_rules_apply_after_law_change():
    s = scene_from_dict({"obstacle": {"points": [0.2, 0.3, 1.5]}})  # ignored for impulse
    with raises("obstacle.points[2] = 1.5"):
        with_value(s, "obstacle.law", "collocation")


# --------------------------------------------------------------------------- output


def test_sample_dt_sample_count_limit():
    with raises("output.sample_dt = 1e-07:", "10000000", "memory"):
        scene_from_dict({"solver": {"t_end": 10.0}, "output": {"sample_dt": 1e-7}})
    s = scene_from_dict({"solver": {"t_end": 10.0}, "output": {"sample_dt": 1e-6}})
    assert s.output.sample_dt == 1e-6
    with raises("output.sample_dt"):  # the rule spans tables: raising t_end trips it too
        with_value(s, "solver.t_end", 100.0)


# --------------------------------------------------------------------------- round trips

ROUND_TRIP_SCENES = {
    "default": Scene(),
    "paper-free": scene_from_dict({"initial": {"displacement": [-1.01]}}),
    "forced-collocation": scene_from_dict({
        **colloc([0.1 + 0.2, 1 / 3, 0.7], restitution=0.7),
        "forcing": {"amplitude": -72.0, "x": 0.123456789012345678, "omega": math.pi**2},
        "solver": {"t_end": math.nextafter(10.0, 11.0), "max_impacts": 7, "time_rtol": 1e-16},
    }),
    "modal-sampled": scene_from_dict({
        "beam": {"modes": 2, "damping": 5e-324},
        "initial": {"modal_displacement": [-0.0, 0.5], "modal_velocity": [1e300, -2.5e-8]},
        "output": {"sample_dt": 0.01},
    }),
}


@pytest.mark.parametrize("name", ROUND_TRIP_SCENES)
def test_dict_round_trip(name):
    s = ROUND_TRIP_SCENES[name]
    d = scene_to_dict(s)
    json.dumps(d)  # plain data only
    assert scene_from_dict(d) == s


@pytest.mark.parametrize("name", ROUND_TRIP_SCENES)
def test_toml_round_trip(name, tmp_path):
    s = ROUND_TRIP_SCENES[name]
    text = scene_to_toml(s)
    assert tomllib.loads(text) == scene_to_dict(s)
    assert load_scene(write(tmp_path, text)) == s


def test_scene_to_dict_is_plain_and_omits_none():
    d = scene_to_dict(Scene())
    assert list(d) == ["beam", "obstacle", "forcing", "initial", "solver", "output"]
    assert d["obstacle"]["points"] == [] and isinstance(d["initial"]["displacement"], list)
    assert "modal_displacement" not in d["initial"] and d["output"] == {}


def test_scene_to_toml_escapes_strings():
    assert sc._toml_value('a"b\\c\n\x01') == '"a\\"b\\\\c\\n\\u0001"'
    assert tomllib.loads("v = " + sc._toml_value('a"b\\c\n\x01\x7f'))["v"] == 'a"b\\c\n\x01\x7f'


finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=50, deadline=None)
@given(amplitude=finite, omega=st.floats(0, 1e300), velocity=st.lists(finite, max_size=6),
       t_end=st.floats(1e-300, 1e300))
def test_toml_round_trip_property(amplitude, omega, velocity, t_end):
    s = scene_from_dict({"forcing": {"amplitude": amplitude, "omega": omega},
                         "initial": {"velocity": velocity}, "solver": {"t_end": t_end}})
    assert scene_from_dict(tomllib.loads(scene_to_toml(s))) == s


# --------------------------------------------------------------------------- dotted paths


def test_valid_paths():
    paths = valid_paths()
    assert paths[:3] == ["beam.modes", "beam.boundary", "beam.damping"]
    assert "obstacle.points" in paths and "output.sample_dt" in paths
    assert "solver.grazing_window" in paths
    assert "initial.modal_velocity" in paths and len(paths) == len(set(paths)) == 31
    assert {"obstacle.exponent", "obstacle.contact_damping", "solver.dt", "solver.rtol",
            "solver.atol", "solver.max_step"} <= set(paths)


def test_flatten_scene():
    flat = flatten_scene(Scene())
    assert flat["beam.modes"] == 4 and flat["obstacle.points"] == []
    optional = {"solver.dt", "solver.max_step"}       # None (not set) by default
    assert set(flat) == set(valid_paths()) - {"initial.modal_displacement",
                                              "initial.modal_velocity", "output.sample_dt"} - optional
    full = flatten_scene(ROUND_TRIP_SCENES["modal-sampled"])
    assert set(full) == set(valid_paths()) - optional
    assert full["initial.modal_velocity"] == [1e300, -2.5e-8]


@pytest.mark.parametrize("path, value, expected", [
    ("forcing.omega", 5, 5.0),
    ("beam.modes", 8, 8),
    ("obstacle.restitution", 0.5, 0.5),
    ("initial.displacement", [-0.5, 0.1], (-0.5, 0.1)),
    ("solver.t_end", 250.0, 250.0),
    ("output.sample_dt", 0.1, 0.1),
    ("initial.modal_velocity", [0, 1, 0, 0], (0.0, 1.0, 0.0, 0.0)),
])
def test_with_value(path, value, expected):
    base = Scene()
    new = with_value(base, path, value)
    assert flatten_scene(new)[path] == (list(expected) if isinstance(expected, tuple) else expected)
    table, key = path.split(".")
    assert getattr(getattr(new, table), key) == expected
    assert base == Scene()  # the original is untouched
    rest = {p: v for p, v in flatten_scene(new).items() if p != path}
    assert rest == {p: v for p, v in flatten_scene(base).items() if p != path}


def test_with_value_can_unset_optional():
    s = with_value(Scene(), "output.sample_dt", 0.5)
    assert with_value(s, "output.sample_dt", None) == Scene()


def test_with_value_bad_path_suggests_and_lists():
    with raises("forcing.omgea: unknown parameter path; did you mean 'forcing.omega'?",
                "valid: beam.modes, beam.boundary"):
        with_value(Scene(), "forcing.omgea", 1.0)


def test_with_value_bare_key_suggests_full_path():
    with raises("omega: unknown parameter path; did you mean 'forcing.omega'?"):
        with_value(Scene(), "omega", 1.0)
    with raises("did you mean 'obstacle.x' or 'forcing.x'?"):
        with_value(Scene(), "x", 0.3)


@pytest.mark.parametrize("path", ["beam", "beam.modes.extra", "", "sweep.start"])
def test_with_value_malformed_paths(path):
    with raises(f"{path}: unknown parameter path", "valid: "):
        with_value(Scene(), path, 1)
