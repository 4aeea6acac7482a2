"""Bad input, everywhere (issue 5): property-based fuzzing of every entry point that reads a file.

Random scene files and sweep files -- wrong types (strings, booleans, lists, tables where numbers
are expected), NaN/inf, negative and huge values, missing tables, unknown tables and keys,
malformed TOML (byte mutations and truncations of valid files), empty files -- are thrown at
``vibroimpact.load_scene``, ``vibroimpact.simulate``, ``vibroimpact.sweep.load_sweep`` and the
CLI (in-process for the bulk, a few cases through a real ``python -m vibroimpact.cli``).

The property: each call either succeeds or raises a ``ValueError`` whose message is one line
that starts with the file name and then names the offending field (a dotted path such as
``beam.modes`` or ``sweep.grid.num``) or says why the file itself is unreadable (TOML syntax,
not UTF-8); validation is silent (no warnings, which would be extra lines on stderr); the CLI
returns 0 or 2, prints exactly one line on stderr on error and never a traceback, and leaves
no output file, temp file or checkpoint directory behind on error.

Never a hang: every simulation that runs here is cheap by construction -- the base scenes cap
``solver.max_steps`` / ``solver.max_impacts``, and a validated scene is only simulated after
those caps are re-applied (so ``t_end = 1e300`` or ``amplitude = 1e300`` is a quick run that
ends with a status, not a long one), with at most 16 modes and 2000 samples, and with the
energy audit switched off when t_end x bandwidth is large (its quadrature is not bounded by
max_steps, see ``cheap``).  Scenes that validate but are not cheap (e.g. ``beam.modes =
2000``, whose sticking system takes seconds to build) are only validated.

Every test uses a fixed seed (``derandomize=True``) and no example database, so CI runs the
same ~2600 examples every time (about 15 s on two cores).  For local bug hunting,
``VIBROIMPACT_FUZZ_SCALE=20`` multiplies the example counts and ``VIBROIMPACT_FUZZ_RANDOM=1``
draws fresh examples on every run.  The regression tests at the end hold, one each, the
inputs that found a bug.
"""

from __future__ import annotations

import contextlib
import copy
import io
import math
import os
import re
import subprocess
import sys
import tempfile
import tomllib
import warnings

import pytest
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st

from vibroimpact import load_scene, simulate
from vibroimpact import scene as sc
from vibroimpact.cli import main
from vibroimpact.scene import LAWS, METHODS, TABLES, scene_from_dict, valid_paths, with_value
from vibroimpact.sweep import (CONTINUATIONS, GRID_KEYS, KINDS, SWEEP_KEYS, TIMING_KEYS,
                               load_sweep, point_scene, sweep_from_dict)

PATHS = valid_paths()
PI2 = math.pi**2

# caps that keep any simulated scene cheap (re-applied to every validated scene before it runs)
CAP_STEPS = 4000
CAP_IMPACTS = 300
CAP_SAMPLES = 2000
CAP_MODES = 16

SCENE_EXAMPLES = {
    "empty": {},
    "free": {"beam": {"modes": 4}, "obstacle": {"x": 0.5, "restitution": 1.0},
             "initial": {"displacement": [-1.01]},
             "solver": {"t_end": 1.0, "max_impacts": CAP_IMPACTS, "max_steps": CAP_STEPS}},
    "forced": {"beam": {"modes": 4, "damping": 0.02},
               "obstacle": {"x": 0.5, "law": "impulse", "restitution": 0.8},
               "forcing": {"amplitude": 72.0, "x": 0.5, "omega": PI2},
               "solver": {"t_end": 1.0, "max_impacts": CAP_IMPACTS, "max_steps": CAP_STEPS}},
    "collocation": {"beam": {"modes": 3}, "obstacle": {"law": "collocation", "points": [0.2, 0.7]},
                    "initial": {"modal_displacement": [-0.5, 0.0, 0.1], "modal_velocity": [0, 0, 0]},
                    "solver": {"t_end": 0.5, "max_steps": CAP_STEPS}, "output": {"sample_dt": 0.05}},
}

DESIGN_TEXT = b"""\
# the DESIGN.md section 4 example, comments and all
[beam]
modes = 4                  # N >= 1
boundary = "pinned-pinned"
damping = 0.0              # modal damping ratio, 0 <= zeta < 1

[obstacle]
x = 0.5                    # 0 < x < 1
law = "impulse"            # "impulse" | "collocation" | "penalty"
restitution = 1.0          # 0 <= R <= 1  (impulse, collocation)
points = [0.2, 0.3, 0.7]   # collocation: exactly modes-1 distinct points in (0,1), none at x
stiffness = 1e12           # penalty: K > 0

[forcing]
amplitude = 72.0
x = 0.5
omega = 9.869604401089358

[initial]
displacement = [-1.01]     # w(x,0) = sum_k a_k sin(k pi x), k = 1..len (any length)
velocity = []              # same form for the initial velocity

[solver]
method = "exact"           # "exact" | "rk4" | "dopri5" (more may come)
t_end = 1.0
max_steps = 4000
"""

SWEEP_EXAMPLES = {
    "omega": {"beam": {"modes": 2, "damping": 0.02}, "obstacle": {"restitution": 0.8},
              "forcing": {"amplitude": 72.0, "omega": PI2},
              "solver": {"max_steps": CAP_STEPS, "max_impacts": CAP_IMPACTS},
              "sweep": {"parameter": "forcing.omega", "start": 8.0, "stop": 12.0, "num": 3,
                        "transient_periods": 2, "record_periods": 4}},
    "file": {"scene": "base.toml",
             "sweep": {"parameter": "forcing.amplitude", "values": [60.0, 72.0],
                       "continuation": "up", "transient_periods": 1, "record_periods": 3,
                       "max_period": 4, "tolerance": 1e-6, "chunks": 2}},
    "grid": {"forcing": {"amplitude": 72.0, "omega": PI2}, "beam": {"modes": 2},
             "solver": {"max_steps": CAP_STEPS, "max_impacts": CAP_IMPACTS},
             "sweep": {"parameter": "forcing.omega", "values": [9.0, 10.0], "continuation": "both",
                       "transient_periods": 1, "record_periods": 2,
                       "grid": {"parameter": "forcing.amplitude", "start": 50.0, "stop": 72.0,
                                "num": 2}}},
    "timing": {"kind": "timing", "forcing": {"amplitude": 72.0, "omega": PI2},
               "solver": {"t_end": 0.3, "max_steps": CAP_STEPS, "max_impacts": CAP_IMPACTS},
               "sweep": {"laws": ["impulse", "penalty"], "methods": ["exact"], "modes": [1, 2],
                         "repeats": 1, "error_samples": 10}},
}
BASE_SCENE_FILE = SCENE_EXAMPLES["forced"]          # what scene = "base.toml" points to


# --------------------------------------------------------------------------- a TOML writer


class Raw(str):
    """TOML text written verbatim: dates, times, integer literals too long for ``str(int)``."""


_BARE = re.compile(r"[A-Za-z0-9_-]+\Z")


def toml_key(key: str) -> str:
    return key if _BARE.match(key) else sc._toml_string(key)


def toml_value(v) -> str:
    if isinstance(v, Raw):
        return str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return sc._toml_string(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml_text(data: dict) -> str:
    """Top-level scalars first, then one [section] per table (nested tables inline)."""
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for name, table in data.items():
        if isinstance(table, dict):
            lines.append(f"\n[{toml_key(name)}]")
            lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- value strategies

NASTY_FLOATS = [math.nan, -math.nan, math.inf, -math.inf, 1e300, -1e300, 1.7976931348623157e308,
                -1.7976931348623157e308, 5e-324, -5e-324, 1e-300, 0.0, -0.0, 1e-16, 1.0 - 1e-16]
NASTY_INTS = [0, -1, 1, -(2**63), 2**63 - 1, 2**63, 2**64, 10**30, -(10**30), 10**400, -(10**400)]
NASTY_TEXT = ["", " ", "nan", "1.0", "4", "true", "exact", "impulse", "pinned-pinned", "a\nb",
              "tab\there", "\u2028", "\x00", "\x7f", "é", "beam.modes", "forcing.omega", "🙂"]
RAW = [Raw("1979-05-27"), Raw("07:32:00"), Raw("1979-05-27T07:32:00Z"), Raw("9" * 5000),
       Raw("0x7fffffffffffffff"), Raw("1_000"), Raw("+inf"), Raw("-nan")]

text_st = st.one_of(st.sampled_from(NASTY_TEXT),
                    st.text(st.characters(codec="utf-8"), max_size=6))
scalar_st = st.one_of(
    st.sampled_from(NASTY_FLOATS), st.sampled_from(NASTY_INTS), st.floats(),
    st.integers(-10, 1000), st.booleans(), text_st, st.sampled_from(RAW))
bad_st = st.one_of(
    scalar_st,
    st.lists(scalar_st, max_size=4),
    st.lists(st.lists(scalar_st, max_size=2), min_size=1, max_size=2),
    st.dictionaries(text_st, scalar_st, max_size=2))


def unit(lo=0.0, hi=1.0):
    return st.floats(lo, hi, allow_nan=False)


def floats_list(lo, hi, max_size=5):
    return st.lists(st.one_of(unit(lo, hi), unit(lo, hi), st.sampled_from(NASTY_FLOATS)),
                    max_size=max_size)


PLAUSIBLE = {
    "beam.modes": st.one_of(st.integers(1, 8), st.sampled_from([0, -3, 2_000, 2_001, 2**63])),
    "beam.boundary": st.sampled_from(["pinned-pinned", "clamped", "Pinned-Pinned", ""]),
    "beam.damping": st.one_of(unit(0, 1), st.sampled_from([1.0, 0.999999999, -1e-300])),
    "obstacle.x": st.one_of(unit(0, 1), st.sampled_from([0.0, 1.0, 1e-20, 1 - 1e-16, 0.25])),
    "obstacle.law": st.sampled_from(LAWS + ("impuls", "Impulse", "")),
    "obstacle.restitution": unit(-0.5, 1.5),
    "obstacle.points": floats_list(-0.1, 1.1),
    "obstacle.stiffness": st.one_of(unit(-10, 1e13), st.sampled_from(NASTY_FLOATS)),
    "obstacle.exponent": st.one_of(unit(0.5, 5.0), st.sampled_from([1.0, 1.5, 4.0, 4.0001])),
    "obstacle.contact_damping": st.one_of(unit(-1, 10), st.sampled_from([0.0, -1e-300])),
    "forcing.amplitude": st.one_of(unit(-300, 300), st.sampled_from(NASTY_FLOATS)),
    "forcing.x": st.one_of(unit(0, 1), st.sampled_from([0.0, 1.0, 1e-20, 1 - 1e-16])),
    "forcing.omega": st.one_of(unit(-1, 100), st.sampled_from(NASTY_FLOATS)),
    "initial.displacement": floats_list(-2, 2),
    "initial.velocity": floats_list(-50, 50),
    "initial.modal_displacement": floats_list(-1, 1),
    "initial.modal_velocity": floats_list(-50, 50),
    "solver.method": st.sampled_from(METHODS + ("Exact", "ode45", "")),
    "solver.t_end": st.one_of(unit(-1, 3), st.sampled_from(NASTY_FLOATS)),
    "solver.max_impacts": st.one_of(st.integers(-1, 500), st.sampled_from(NASTY_INTS)),
    "solver.max_steps": st.one_of(st.integers(-1, 5000), st.sampled_from(NASTY_INTS)),
    "solver.penetration_tol": st.one_of(unit(-1e-3, 2e-3), st.sampled_from(NASTY_FLOATS)),
    "solver.time_rtol": st.one_of(unit(-1e-3, 2e-3), st.sampled_from(NASTY_FLOATS)),
    "solver.chatter_velocity_tol": st.one_of(unit(-0.5, 1.5), st.sampled_from(NASTY_FLOATS)),
    "solver.grazing_window": st.one_of(unit(-0.5, 2.5), st.sampled_from(NASTY_FLOATS)),
    "solver.energy_audit": st.booleans(),
    "solver.dt": st.one_of(unit(-1e-3, 2e-2), st.sampled_from(NASTY_FLOATS)),
    "solver.rtol": st.one_of(unit(-1e-3, 1.5), st.sampled_from([1e-16, 1e-15, 1.0])),
    "solver.atol": st.one_of(unit(-1e-3, 1e-3), st.sampled_from(NASTY_FLOATS)),
    "solver.max_step": st.one_of(unit(-1, 1), st.sampled_from(NASTY_FLOATS)),
    "output.sample_dt": st.one_of(unit(-0.1, 0.5), st.sampled_from(NASTY_FLOATS)),
}
assert set(PLAUSIBLE) == set(PATHS), "a new scene field needs a plausible-value strategy"

UNKNOWN_NAMES = ["mode", "Modes", "t_end", "omega ", "", " ", "a\nb", "a\rb", "\u2028", "\x1b[31m",
                 "beam.modes", "sweep", "[x]", "#", "é", "scene"]
unknown_st = st.one_of(st.sampled_from(UNKNOWN_NAMES), text_st)


def field_value(path):
    """Mostly plausible values for the field (to reach the deeper rules), often plain garbage."""
    return st.one_of(PLAUSIBLE[path], PLAUSIBLE[path], bad_st)


@st.composite
def scene_op(draw, tables=TABLES):
    kind = draw(st.sampled_from(["set", "set", "set", "set", "del_key", "del_table",
                                 "unknown_key", "unknown_table", "not_a_table"]))
    if kind == "set":
        path = draw(st.sampled_from([p for p in PATHS if p.split(".")[0] in tables]))
        return ("set", path, draw(field_value(path)))
    if kind == "del_key":
        return ("del_key", draw(st.sampled_from(PATHS)), None)
    if kind == "del_table":
        return ("del_table", draw(st.sampled_from(TABLES)), None)
    if kind == "unknown_key":
        return ("unknown_key", f"{draw(st.sampled_from(TABLES))}", (draw(unknown_st), draw(bad_st)))
    if kind == "unknown_table":
        return ("unknown_table", draw(unknown_st), draw(st.one_of(bad_st, st.just({"modes": 2}))))
    return ("not_a_table", draw(st.sampled_from(TABLES)), draw(scalar_st))


def apply_ops(data: dict, ops) -> tuple[dict, list[str]]:
    """Apply scene operations; return the new dict and the names an error may start with."""
    data = copy.deepcopy(data)
    names = []
    for kind, where, value in ops:
        if kind == "set":
            table, key = where.split(".")
            if not isinstance(data.get(table), dict):
                data[table] = {}
            data[table][key] = value
            names += [where]
        elif kind == "del_key":
            table, key = where.split(".")
            if isinstance(data.get(table), dict):
                data[table].pop(key, None)
        elif kind == "del_table":
            data.pop(where, None)
        elif kind == "unknown_key":
            key, v = value
            if not isinstance(data.get(where), dict):
                data[where] = {}
            data[where][key] = v
            names += [f"{where}.{key}", f"{where}.{key!r}"]
        elif kind == "unknown_table":
            data[where] = value
            names += [where, repr(where)]
        else:
            data[where] = value
            names += [where]
    return data, names


# --------------------------------------------------------------------------- the property

SWEEP_FIELDS = (["scene", "kind", "sweep", "sweep point", "sweep case"]
                + [f"sweep.{k}" for k in SWEEP_KEYS + TIMING_KEYS]
                + [f"sweep.grid.{k}" for k in GRID_KEYS])
FILE_PROBLEMS = ("invalid TOML", "not a UTF-8 text file", "scene file not found",
                 "sweep file not found", "cannot read")
HEADS = tuple(PATHS) + TABLES + tuple(SWEEP_FIELDS)


def one_line(msg: str) -> None:
    assert msg, "empty error message"
    assert len(msg.splitlines()) == 1 and "\n" not in msg, f"multi-line message: {msg!r}"
    assert "Traceback" not in msg


def check_error(err: BaseException, path: str, extra: list[str] = ()) -> str:
    """A bad file must end in one ValueError line: ``<file>: <field or file problem>...``."""
    assert isinstance(err, ValueError), f"{type(err).__name__} instead of ValueError: {err!r}"
    msg = str(err)
    one_line(msg)
    assert msg.startswith(f"{path}: "), f"message does not start with the file name: {msg!r}"
    rest = msg[len(path) + 2:]
    heads = HEADS + tuple(extra)
    assert rest.startswith(FILE_PROBLEMS) or rest.startswith(heads), \
        f"message does not name the field: {msg!r}"
    return msg


@contextlib.contextmanager
def no_warnings():
    """Validation must be silent: a warning is an extra stderr line in the CLI."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    assert not caught, f"warnings during validation: {[str(w.message) for w in caught]}"


def load(loader, path, extra=()):
    """Run a loader under the property; return the result or None after a checked error."""
    try:
        with no_warnings():
            return loader(path)
    except Exception as err:  # noqa: BLE001 - the property decides what is acceptable
        msg = check_error(err, path, list(extra))
        note(f"rejected: {msg}")
        event("rejected")
        return None


AUDIT_BUDGET = 1e5
"""Largest t_end x bandwidth simulated with solver.energy_audit on (see ``cheap``)."""


def cheap(scene):
    """The capped copy of a validated scene that is cheap to simulate, or None if none is.

    max_steps and max_impacts bound the event loop, but not the energy audit: its quadrature
    costs ~ t_end x (omega_N + forcing omega) however few steps the run takes (forcing.omega =
    1e14 would run for years), so beyond AUDIT_BUDGET the audit is switched off instead.
    """
    s = scene.solver
    if scene.beam.modes > CAP_MODES:
        return None
    scene = with_value(scene, "solver.max_steps", min(s.max_steps, CAP_STEPS))
    scene = with_value(scene, "solver.max_impacts", min(s.max_impacts, CAP_IMPACTS))
    dt = scene.output.sample_dt
    if dt is not None and s.t_end / dt > CAP_SAMPLES:
        scene = with_value(scene, "solver.t_end", CAP_SAMPLES * dt)
    f = scene.forcing
    forced = f.amplitude != 0.0 and f.omega > 0.0
    omega_n = (scene.beam.modes * math.pi) ** 2
    bandwidth = max(omega_n + (f.omega if forced else 0.0),
                    2.0 * omega_n if scene.beam.damping > 0.0 else 0.0)
    if (s.energy_audit and (forced or scene.beam.damping > 0.0)
            and scene.solver.t_end * bandwidth > AUDIT_BUDGET):
        scene = with_value(scene, "solver.energy_audit", False)
    return scene


def check_simulation(scene):
    """A validated scene runs (any status) or fails with a one-line ValueError."""
    quick = cheap(scene)
    if quick is None:
        event("valid, too costly to simulate")
        return
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # overflow in 1e300 scenes
            ds = simulate(quick)
    except ValueError as err:
        one_line(str(err))
        note(f"simulate refused: {err}")
        event("simulate: ValueError")
        return
    event(f"simulated: {ds.attrs['status']}")
    assert ds.attrs["status"] in ("ok", "chatter", "max_impacts", "max_steps", "nonfinite",
                                  "root_failed"), ds.attrs["status"]


SCALE = float(os.environ.get("VIBROIMPACT_FUZZ_SCALE", "1"))
"""Local exploration: VIBROIMPACT_FUZZ_SCALE=20 runs 20 times the examples (CI: 1)."""
RANDOM = os.environ.get("VIBROIMPACT_FUZZ_RANDOM", "") not in ("", "0")
"""Local exploration: VIBROIMPACT_FUZZ_RANDOM=1 draws new examples every run (CI: fixed seed)."""


def fuzz_settings(n, deadline_ms):
    return settings(max_examples=max(1, int(n * SCALE)), derandomize=not RANDOM, database=None,
                    deadline=deadline_ms,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.large_base_example])


@pytest.fixture(scope="module", autouse=True)
def warm():
    """Load the compiled kernels and netCDF writer once, so no example pays for them."""
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "w.toml")
        with open(path, "w") as fh:
            fh.write(toml_text(SCENE_EXAMPLES["free"]))
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["simulate", path, "-o", os.path.join(d, "w.nc"), "--quiet"]) == 0


def write(path, content):
    with open(path, "wb" if isinstance(content, bytes) else "w", encoding=None
              if isinstance(content, bytes) else "utf-8") as fh:
        fh.write(content)
    return path


# --------------------------------------------------------------------------- scene files


@fuzz_settings(800, 3000)
@given(base=st.sampled_from(sorted(SCENE_EXAMPLES)), ops=st.lists(scene_op(), min_size=1, max_size=4))
def test_fuzz_scene_files(base, ops):
    data, names = apply_ops(SCENE_EXAMPLES[base], ops)
    text = toml_text(data)
    if "9" * 5000 not in text:
        tomllib.loads(text)                      # the writer itself makes valid TOML
    with tempfile.TemporaryDirectory() as d:
        path = write(os.path.join(d, "scene.toml"), text)
        scene = load(load_scene, path, names)
    if scene is not None:
        assert scene == scene_from_dict(sc.scene_to_dict(scene))
        check_simulation(scene)


INTERESTING = [b"[", b"]", b"=", b'"', b"'", b"\n", b"#", b".", b",", b"{", b"}", b"0", b"e", b"-",
               b"+", b"_", b"\\", b"\x00", b"\xff", b"\xc3", "é".encode(), b"inf", b"nan",
               b"[[", b"]]", b"9" * 30, b"true", b"1979-05-27", b"\r", b"\t", b"\xef\xbb\xbf",
               b'"""', b"[beam]\n", b"modes = 2\n", b"\n[solver]\nt_end = 1e300\n"]
edit_st = st.tuples(st.sampled_from(["insert", "replace", "delete", "truncate"]),
                    st.floats(0, 1), st.one_of(st.sampled_from(INTERESTING),
                                               st.binary(min_size=1, max_size=3)))


def mutate(data: bytes, edits) -> bytes:
    for op, where, chunk in edits:
        i = int(where * len(data))
        if op == "insert":
            data = data[:i] + chunk + data[i:]
        elif op == "replace":
            data = data[:i] + chunk + data[i + len(chunk):]
        elif op == "delete":
            data = data[:i] + data[i + len(chunk) * 3:]
        else:
            data = data[:i]
    return data


BASE_TEXTS = [DESIGN_TEXT, b"", b"\n", b"   \n\t\n", b"# only a comment\n"] + [
    toml_text(SCENE_EXAMPLES[k]).encode() for k in sorted(SCENE_EXAMPLES)]


@fuzz_settings(600, 3000)
@given(base=st.sampled_from(BASE_TEXTS), edits=st.lists(edit_st, max_size=4))
def test_fuzz_malformed_scene_text(base, edits):
    raw = mutate(base, edits)
    note(repr(raw))
    with tempfile.TemporaryDirectory() as d:
        path = write(os.path.join(d, "scene.toml"), raw)
        # unknown keys or tables a mutation creates may be named anything: take them from the file
        extra = []
        try:
            parsed = tomllib.loads(raw.decode())
            for name, table in parsed.items():
                extra += [name, repr(name)]
                if isinstance(table, dict):
                    extra += [f"{name}.{k}" for k in table] + [f"{name}.{k!r}" for k in table]
        except (ValueError, RecursionError):
            pass
        scene = load(load_scene, path, extra)
    if scene is not None:
        check_simulation(scene)


# --------------------------------------------------------------------------- sweep files

SWEEP_PLAUSIBLE = {
    "parameter": st.sampled_from(PATHS + ["forcing.omeg", "omega", "", "forcing", "a.b.c",
                                          "beam.modes.x", ".", "a\nb"]),
    "start": st.one_of(unit(-5, 40), st.sampled_from(NASTY_FLOATS), st.sampled_from(NASTY_INTS)),
    "stop": st.one_of(unit(-5, 40), st.sampled_from(NASTY_FLOATS), st.sampled_from(NASTY_INTS)),
    "num": st.one_of(st.integers(-1, 4), st.sampled_from([0, 2**63, 10**9, 10_000_001, 1.0, 3.5])),
    "values": st.lists(st.one_of(unit(0.5, 40), st.integers(-2, 5), st.sampled_from(
        ["impulse", "collocation", "exact", "x", ""] + NASTY_FLOATS + NASTY_INTS)), max_size=4),
    "continuation": st.sampled_from(CONTINUATIONS + ("Up", "", "sideways")),
    "transient_periods": st.one_of(st.integers(-1, 3), st.sampled_from(NASTY_INTS)),
    "record_periods": st.one_of(st.integers(-1, 4), st.sampled_from(NASTY_INTS)),
    "max_period": st.one_of(st.integers(-1, 8), st.sampled_from(NASTY_INTS)),
    "tolerance": st.one_of(unit(-0.1, 1.1), st.sampled_from(NASTY_FLOATS)),
    "chunks": st.one_of(st.integers(-1, 5), st.sampled_from(NASTY_INTS)),
    "stability": st.one_of(st.booleans(), st.sampled_from([0, 1, "true", "yes", 1.0])),
    "grid": st.one_of(st.fixed_dictionaries({"parameter": st.sampled_from(
        ["forcing.amplitude", "forcing.omega", "beam.damping", "obstacle.law", "beam.modes"]),
        "values": st.lists(st.one_of(unit(0, 80), st.integers(1, 3)), min_size=1, max_size=3)}),
        st.fixed_dictionaries({"parameter": st.just("forcing.amplitude"), "start": unit(0, 80),
                               "stop": unit(0, 80), "num": st.sampled_from([1, 2, 10**8])}),
        bad_st),
    "laws": st.lists(st.sampled_from(LAWS + ("impuls", "")), max_size=3),
    "methods": st.lists(st.sampled_from(METHODS + ("ode45",)), max_size=3),
    "modes": st.lists(st.one_of(st.integers(-1, 4), st.sampled_from(NASTY_INTS)), max_size=3),
    "repeats": st.one_of(st.integers(-1, 2), st.sampled_from(NASTY_INTS)),
    "error_samples": st.one_of(st.integers(-1, 20), st.sampled_from(NASTY_INTS)),
    "settings": st.one_of(
        st.dictionaries(st.sampled_from(METHODS + ("ode45", "")), st.one_of(
            st.fixed_dictionaries({"rtol": st.one_of(unit(-1e-3, 1.5),
                                                     st.lists(unit(1e-12, 1e-3), max_size=3))}),
            st.fixed_dictionaries({"dt": st.one_of(unit(-1e-3, 2e-2), st.lists(
                st.one_of(unit(1e-4, 2e-2), st.sampled_from(NASTY_FLOATS)), max_size=3))}),
            st.fixed_dictionaries({"t_end": unit(0, 2)}), st.just({"typo": 1.0}), bad_st),
            max_size=3),
        bad_st),
}
assert set(SWEEP_PLAUSIBLE) == set(SWEEP_KEYS + TIMING_KEYS)
GRID_PLAUSIBLE = {k: SWEEP_PLAUSIBLE[k] for k in GRID_KEYS}
SCENE_REFS = ["base.toml", "missing.toml", ".", "bad.toml", "notutf8.toml", "", "base.toml\x00",
              "/nonexistent/dir/x.toml"]


@st.composite
def sweep_op(draw):
    kind = draw(st.sampled_from(["sweep"] * 6 + ["grid"] * 2 + ["del_sweep", "top", "scene"] * 2))
    if kind == "sweep":
        key = draw(st.sampled_from(SWEEP_KEYS + TIMING_KEYS + ("paramter", "a\nb", "")))
        value = draw(st.one_of(SWEEP_PLAUSIBLE[key], SWEEP_PLAUSIBLE[key], bad_st)
                     if key in SWEEP_PLAUSIBLE else bad_st)
        return ("sweep", key, value)
    if kind == "grid":
        key = draw(st.sampled_from(GRID_KEYS + ("continuation", "x\ny")))
        value = draw(st.one_of(GRID_PLAUSIBLE[key], bad_st) if key in GRID_PLAUSIBLE else bad_st)
        return ("grid", key, value)
    if kind == "del_sweep":
        return ("del_sweep", draw(st.sampled_from(SWEEP_KEYS + TIMING_KEYS + ("*",))), None)
    if kind == "top":
        key = draw(st.sampled_from(["kind", "kind", "scene", "sweep", "extra", "a\nb"]))
        value = draw(st.one_of(st.sampled_from(KINDS + ("Timing", "")), st.sampled_from(SCENE_REFS),
                               bad_st))
        return ("top", key, value)
    return ("scene", None, draw(scene_op()))


def apply_sweep_ops(data: dict, ops) -> tuple[dict, list[str]]:
    data = copy.deepcopy(data)
    names = []
    for kind, key, value in ops:
        if kind in ("sweep", "grid", "del_sweep") and not isinstance(data.get("sweep"), dict):
            data["sweep"] = {}
        if kind == "sweep":
            data["sweep"][key] = value
            names += [f"sweep.{key}", f"sweep.{key!r}"]
        elif kind == "grid":
            if not isinstance(data["sweep"].get("grid"), dict):
                data["sweep"]["grid"] = {}
            data["sweep"]["grid"][key] = value
            names += [f"sweep.grid.{key}", f"sweep.grid.{key!r}"]
        elif kind == "del_sweep":
            if key == "*":
                data.pop("sweep")
            else:
                data["sweep"].pop(key, None)
        elif kind == "top":
            data[key] = value
            names += [key, repr(key)]
        else:                                   # a scene operation on the inline tables
            if "scene" in data:
                data.pop("scene")
                data.update(copy.deepcopy(BASE_SCENE_FILE))
            scene_part = {k: v for k, v in data.items() if k in TABLES or k not in
                          ("scene", "kind", "sweep")}
            rest = {k: v for k, v in data.items() if k not in scene_part}
            scene_part, more = apply_ops(scene_part, [value])
            data = {**rest, **scene_part}
            names += more
    return data, names


def sweep_is_cheap(spec) -> bool:
    if spec.n_points > 6:
        return False
    if spec.kind == "timing":
        laws, methods, modes = (a.values for a in spec.axes)
        s = spec.base.solver
        return (len(laws) * len(methods) * len(modes) * (spec.repeats + 2) <= 40
                and max(modes) <= CAP_MODES and s.max_steps <= CAP_STEPS
                and s.max_impacts <= CAP_IMPACTS and spec.error_samples <= CAP_SAMPLES)
    if spec.transient_periods + spec.record_periods > 20:
        return False
    for pid in range(spec.n_points // len(spec.directions)):
        s = point_scene(spec, pid)
        if (s.beam.modes > CAP_MODES or s.solver.max_steps > CAP_STEPS
                or s.solver.max_impacts > CAP_IMPACTS):
            return False
    return True


def sweep_dir(d):
    write(os.path.join(d, "base.toml"), toml_text(BASE_SCENE_FILE))
    write(os.path.join(d, "bad.toml"), "[beam]\nmodes = 'four'\n")
    write(os.path.join(d, "notutf8.toml"), b"[beam]\nmodes = \xff\n")


def run_cli(argv):
    """main(argv) in-process: (code, stdout, stderr, warnings); argparse exits count as codes."""
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught, \
            contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        warnings.simplefilter("always")
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue(), [str(w.message) for w in caught]


def check_cli(argv, d, before, expect_ok=None):
    """Run the CLI; check the exit status, stderr and the files it leaves in ``d``."""
    code, out, err, caught = run_cli(argv)
    note(f"cli {argv[0]}: code {code}, stderr {err!r}")
    event(f"cli {argv[0]}: exit {code}")
    assert code in (0, 1, 2), (code, err)
    assert "Traceback" not in err and "Traceback" not in out
    if code == 1:            # the run was written but ended with a status other than ok
        assert argv[0] == "simulate", (code, err)
        assert err.startswith("vibroimpact: run ended with status ") and "status ok" not in err
    after = set(os.listdir(d))
    output = argv[argv.index("-o") + 1]
    if code == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("vibroimpact: error: "), err
        assert not caught, f"warnings on the error path (extra stderr lines): {caught}"
        assert after == before, f"files left behind on error: {sorted(after - before)}"
    else:
        assert os.path.isfile(output)
        new = after - before - {os.path.basename(output)}
        if argv[0] == "plot":                      # the figure's caption, beside it
            new -= {os.path.splitext(os.path.basename(output))[0] + ".txt"}
        assert not new, f"temp or checkpoint files left behind: {sorted(new)}"
        if os.path.basename(output) + ".parts" not in before:      # not the user's own
            assert not os.path.exists(output + ".parts")
    if expect_ok is not None:
        assert (code != 2) == expect_ok, (code, err)
    return code, err


SWEEP_ARGS = [[], [], [], ["--jobs", "1"], ["--jobs", "0"], ["--jobs", "x"], ["--resume"],
              ["--jobs", "1", "--scheduler", "tcp://127.0.0.1:9"], ["--dask-local", "0"],
              ["--scheduler", "tcp://127.0.0.1:9", "--dask-local", "1"], ["--bogus"]]
SWEEP_OUTPUTS = ["out.nc"] * 4 + ["missing/out.nc", "adir", "stale", "parts_file"]


@fuzz_settings(500, 8000)
@given(base=st.sampled_from(sorted(SWEEP_EXAMPLES)), ops=st.lists(sweep_op(), max_size=3),
       args=st.sampled_from(SWEEP_ARGS), output=st.sampled_from(SWEEP_OUTPUTS))
def test_fuzz_sweep_files(base, ops, args, output):
    data, names = apply_sweep_ops(SWEEP_EXAMPLES[base], ops)
    text = toml_text(data)
    with tempfile.TemporaryDirectory() as d:
        sweep_dir(d)
        path = write(os.path.join(d, "sweep.toml"), text)
        spec = load(load_sweep, path, names)
        if spec is not None and not sweep_is_cheap(spec):
            event("valid, too costly to run")
            return
        out = os.path.join(d, output)
        if output == "adir":
            os.mkdir(out)
        elif output == "stale":                 # checkpoints of another sweep
            out = os.path.join(d, "out.nc")
            os.mkdir(out + ".parts")
            write(os.path.join(out + ".parts", "chunk-000000.npz"), b"junk")
        elif output == "parts_file":            # <output>.parts is a file
            out = os.path.join(d, "out.nc")
            write(out + ".parts", b"")
        before = set(os.listdir(d))
        ok = spec is not None and not (set(args) & {"0", "x", "--bogus", "--scheduler"}) \
            and output == "out.nc"
        check_cli(["sweep", path, "-o", out, "--quiet", *args], d, before, expect_ok=ok or None)


SCALAR_PATHS = [p for p in PATHS if p.split(".")[1] not in
                ("points", "displacement", "velocity", "modal_displacement", "modal_velocity")]


@fuzz_settings(200, 8000)
@given(path=st.sampled_from(SCALAR_PATHS), data=st.data(),
       continuation=st.sampled_from(CONTINUATIONS), grid=st.booleans(),
       base=st.sampled_from(["omega", "grid"]))
def test_fuzz_sweeps_that_validate_also_run(path, data, continuation, grid, base):
    """Any scalar parameter, values the scene may accept: a sweep that loads must run."""
    values = data.draw(st.lists(PLAUSIBLE[path], min_size=1, max_size=3, unique_by=repr))
    doc = copy.deepcopy(SWEEP_EXAMPLES[base])
    doc["sweep"].update(parameter=path, values=values, continuation=continuation)
    for key in ("start", "stop", "num"):
        doc["sweep"].pop(key, None)
    if not grid:
        doc["sweep"].pop("grid", None)
    with tempfile.TemporaryDirectory() as d:
        path_ = write(os.path.join(d, "sweep.toml"), toml_text(doc))
        spec = load(load_sweep, path_, [path, f"sweep.values[{len(values)}]"])
        if spec is None or not sweep_is_cheap(spec):
            event("rejected or too costly" if spec is None else "valid, too costly to run")
            return
        before = set(os.listdir(d))
        check_cli(["sweep", path_, "-o", os.path.join(d, "out.nc"), "--quiet"], d, before,
                  expect_ok=True)


def test_sweep_from_dict_rejects_non_tables():
    for data in ([], "x", 3, None):
        with pytest.raises(ValueError, match="sweep file"):
            sweep_from_dict(data)


# --------------------------------------------------------------------------- the CLI

T_END_ARGS = [None, "1", "0", "-1", "nan", "inf", "-inf", "1e300", "abc", "", "0x10", "1e-320"]
METHOD_ARGS = [None, "exact", "rk4", "bogus", "", "Exact", "a\nb"]
OUTPUTS = ["out.nc", "missing/out.nc", "adir", "out", ".hidden.nc"]


@fuzz_settings(400, 8000)
@given(base=st.sampled_from(sorted(SCENE_EXAMPLES)), ops=st.lists(scene_op(), max_size=3),
       t_end=st.sampled_from(T_END_ARGS), method=st.sampled_from(METHOD_ARGS),
       output=st.sampled_from(OUTPUTS), scene_name=st.sampled_from(["scene.toml"] * 5 +
                                                                  ["missing.toml", "adir"]),
       quiet=st.booleans())
def test_fuzz_cli_simulate(base, ops, t_end, method, output, scene_name, quiet):
    data, _ = apply_ops(SCENE_EXAMPLES[base], ops)
    if isinstance(data.get("solver"), dict):         # cheap unless an operation says otherwise
        data["solver"].setdefault("max_steps", CAP_STEPS)
        data["solver"].setdefault("max_impacts", CAP_IMPACTS)
    with tempfile.TemporaryDirectory() as d:
        os.mkdir(os.path.join(d, "adir"))
        write(os.path.join(d, "scene.toml"), toml_text(data))
        scene_path = os.path.join(d, scene_name)
        argv = ["simulate", scene_path, "-o", os.path.join(d, output)]
        argv += ["--t-end", t_end] if t_end is not None else []
        argv += ["--method", method] if method is not None else []
        argv += ["--quiet"] if quiet else []
        # only run what is cheap: a scene that validates must stay under the caps
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                scene = load_scene(scene_path)
                scene = with_value(scene, "solver.t_end", float(t_end)) if t_end else scene
        except (ValueError, OverflowError):
            scene = None
        if scene is not None and cheap(scene) != scene:
            event("valid, too costly to run")
            return
        before = set(os.listdir(d))
        check_cli(argv, d, before)


def _sim_bytes():
    with tempfile.TemporaryDirectory() as d:
        path = write(os.path.join(d, "s.toml"), toml_text(SCENE_EXAMPLES["free"]))
        out = os.path.join(d, "s.nc")
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["simulate", path, "-o", out, "--quiet"]) == 0
        with open(out, "rb") as fh:
            return fh.read()


_SIM_NC: list[bytes] = []
PLOT_INPUTS = ["sim", "scene", "sweep", "empty", "garbage", "missing", "adir"]


@fuzz_settings(120, 8000)
@given(kind=st.sampled_from(PLOT_INPUTS), edits=st.lists(edit_st, max_size=2),
       output=st.sampled_from(["fig.png", "fig.txt", "fig", "missing/fig.png", "adir"]))
def test_fuzz_cli_plot(kind, edits, output):
    """``plot`` given a simulation (drawn, unless damaged) or anything but a dataset."""
    if not _SIM_NC:
        _SIM_NC.append(_sim_bytes())
    content = {"sim": _SIM_NC[0], "scene": DESIGN_TEXT, "empty": b"", "garbage": b"\x89HDF\r\n\x1a\n",
               "sweep": toml_text(SWEEP_EXAMPLES["omega"]).encode()}.get(kind)
    with tempfile.TemporaryDirectory() as d:
        os.mkdir(os.path.join(d, "adir"))
        path = os.path.join(d, "adir" if kind == "adir" else "data.nc")
        if content is not None:
            write(path, mutate(content, edits) if edits and kind == "sim" else content)
        before = set(os.listdir(d))
        check_cli(["plot", path, "-o", os.path.join(d, output)], d, before,
                  expect_ok=None if kind == "sim" and output == "fig.png" else False)


# --------------------------------------------------------------------------- real processes

SUBPROCESS_CASES = {
    "not_utf8": (b"[beam]\nmodes = \xff\xfe\n", "scene.toml: not a UTF-8 text file"),
    "huge_int": (b"[forcing]\namplitude = " + b"9" * 400 + b"\n", "forcing.amplitude"),
    "newline_key": (b'[beam]\n"a\\nb" = 1\n', "beam.'a\\nb': unknown key"),
    "truncated": (DESIGN_TEXT[:200], "scene.toml: invalid TOML"),
    "overflow": (b"[initial]\ndisplacement = [1e308, 0.0, -1e308]\n", "initial.displacement"),
    "deep": (b"[initial]\ndisplacement = " + b"[" * 3000 + b"]" * 3000 + b"\n", "scene.toml"),
}


def test_cli_subprocess_never_prints_a_traceback(tmp_path):
    """A real interpreter: exit status 2, exactly one stderr line, no output file."""
    procs = {}
    env = {**os.environ, "PYTHONWARNINGS": "default"}
    for name, (content, _) in SUBPROCESS_CASES.items():
        d = tmp_path / name
        d.mkdir()
        (d / "scene.toml").write_bytes(content)
        procs[name] = subprocess.Popen(
            [sys.executable, "-m", "vibroimpact.cli", "simulate", "scene.toml", "-o", "out.nc"],
            cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    sweep_dir = tmp_path / "sweep"
    sweep_dir.mkdir()
    (sweep_dir / "s.toml").write_text('[forcing]\nomega = 1.0\n[sweep]\nparameter = "forcing.x"\n'
                                      'start = 0.1\nstop = 0.9\nnum = 1e300\n')
    procs["sweep"] = subprocess.Popen(
        [sys.executable, "-m", "vibroimpact.cli", "sweep", "s.toml", "-o", "out.nc"],
        cwd=sweep_dir, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    expected = {**{k: v[1] for k, v in SUBPROCESS_CASES.items()}, "sweep": "sweep.num = 1e+300"}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        err = err.decode()
        assert proc.returncode == 2, (name, err)
        assert "Traceback" not in err, (name, err)
        lines = err.splitlines()
        assert len(lines) == 1, (name, err)
        assert lines[0].startswith("vibroimpact: error: ") and expected[name] in lines[0], (name, err)
        cwd = tmp_path / name
        assert sorted(os.listdir(cwd)) == (["s.toml"] if name == "sweep" else ["scene.toml"]), name


# --------------------------------------------------------------------------- regressions
# One test per bug the fuzzing found, with the input that triggered it.


def scene_file(tmp_path, content, name="scene.toml"):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(path)


def expect_error(loader, path, *parts):
    """The loader fails with one silent ValueError line that contains every part, in order."""
    with no_warnings(), pytest.raises(ValueError) as info:
        loader(path)
    msg = str(info.value)
    one_line(msg)
    assert re.search(".*".join(map(re.escape, parts)), msg), msg
    return msg


def test_integer_beyond_float_range_is_a_value_error(tmp_path):
    # was OverflowError: int too large to convert to float
    path = scene_file(tmp_path, "[forcing]\namplitude = " + "9" * 400 + "\n")
    expect_error(load_scene, path, f"{path}: forcing.amplitude = 99999...99 (400 digits): "
                 "must be a finite number")
    with pytest.raises(ValueError, match=r"forcing.omega = -10000...00 \(401 digits\)"):
        with_value(sc.Scene(), "forcing.omega", -(10**400))
    with pytest.raises(ValueError, match="beam.modes = <integer of about 6021 digits>"):
        with_value(sc.Scene(), "beam.modes", 2**20000)


def test_file_that_is_not_utf8_names_the_file(tmp_path):
    # was a bare UnicodeDecodeError: 'utf-8' codec can't decode byte 0xff ...
    path = scene_file(tmp_path, b"[beam]\nmodes = \xff\n")
    expect_error(load_scene, path, f"{path}: not a UTF-8 text file (byte 15)")
    sweep = scene_file(tmp_path, b'scene = "scene.toml"\n[sweep]\nparameter = "forcing.omega"\n'
                       b"values = [1.0]\n", "sweep.toml")
    expect_error(load_sweep, sweep, f"{sweep}: scene = 'scene.toml': {path}: not a UTF-8")


def test_integer_literal_too_long_to_parse_names_the_file(tmp_path):
    # was a bare ValueError "Exceeds the limit (4300 digits) ..." without the file name
    path = scene_file(tmp_path, "[beam]\nmodes = " + "9" * 5000 + "\n")
    expect_error(load_scene, path, f"{path}: invalid TOML: Exceeds the limit")
    expect_error(load_sweep, path, f"{path}: invalid TOML: Exceeds the limit")


def test_deeply_nested_arrays_are_invalid_toml(tmp_path):
    # was RecursionError from the TOML parser
    path = scene_file(tmp_path, "[initial]\ndisplacement = " + "[" * 3000 + "]" * 3000 + "\n")
    expect_error(load_scene, path, f"{path}: invalid TOML: arrays or tables nested too deeply")
    expect_error(load_sweep, path, f"{path}: invalid TOML: arrays or tables nested too deeply")


@pytest.mark.parametrize("text, loader, expected", [
    ('[beam]\n"a\\nb" = 1\n', load_scene, "beam.'a\\nb': unknown key"),
    ('["a\\nb"]\n', load_scene, "'a\\nb': unknown table"),
    ('["\\u2028"]\n', load_scene, "'\\u2028': unknown table"),
    ('[" beam"]\n', load_scene, "' beam': unknown table; did you mean 'beam'?"),
    ('"a\\nb" = 1\n', load_sweep, "'a\\nb': unknown key or table"),
    ('[sweep]\n"a\\nb" = 1\n', load_sweep, "sweep.'a\\nb': unknown key"),
    ('[sweep]\nparameter = "a\\nb"\nvalues = [1]\n', load_sweep,
     "sweep.parameter: 'a\\nb': unknown parameter path"),
])
def test_names_with_line_breaks_are_quoted(tmp_path, text, loader, expected):
    # were messages spanning two lines ("beam.a" / "b: unknown key ...")
    path = scene_file(tmp_path, text)
    expect_error(loader, path, f"{path}: {expected}")


def test_work_limits_fit_the_kernels():
    # was numba TypingError ("non-precise type pyobject") from simulate for max_impacts = 10**30
    for key in ("max_impacts", "max_steps"):
        with pytest.raises(ValueError, match=rf"solver.{key} = 10000...00 \(31 digits\): "
                                             r"must be an integer <= 1000000000000000"):
            scene_from_dict({"solver": {key: 10**30}})
    scene = scene_from_dict({"solver": {"max_impacts": 10**15, "max_steps": 10**15, "t_end": 0.1},
                             "initial": {"displacement": [-1.01]}})
    assert simulate(scene).attrs["status"] == "ok"


@pytest.mark.parametrize("x", [1e-300, 1e-20, 9e-14, 1 - 1e-16, 1 - 5e-14])
def test_stop_on_a_support_is_rejected(x):
    # was ValueError "negative dimensions are not allowed" from the sticking system in simulate
    with pytest.raises(ValueError, match=r"obstacle.x = .*: must be at least 1e-13 from the supports"):
        scene_from_dict({"obstacle": {"x": x}, "initial": {"displacement": [-1.01]}})
    scene = scene_from_dict({"obstacle": {"x": 1e-12}, "initial": {"displacement": [-1.01]},
                             "solver": {"t_end": 0.5, "max_steps": CAP_STEPS}})
    assert simulate(scene).attrs["status"] in ("ok", "max_steps")


def test_overflowing_initial_displacement_is_rejected_silently():
    # were RuntimeWarnings (overflow in matmul: extra stderr lines) and a w(x_i, 0) = -inf or
    # nan that passed the penetration check
    for disp, w in [([0, 0, -1e308, 0, 1e308], "inf"), ([-1e308, 0.0, 1e308], "-inf")]:
        with no_warnings(), pytest.raises(ValueError, match=rf"^initial.displacement: "
                                                            rf"w\(x_i=0.5, 0\) = {w} is not finite"):
            scene_from_dict({"beam": {"modes": 1}, "initial": {"displacement": disp}})
    with no_warnings(), pytest.raises(ValueError, match=r"^initial.modal_displacement: .* = -inf"):
        scene_from_dict({"beam": {"modes": 3},
                         "initial": {"modal_displacement": [-1e308, 0.0, 1e308]}})
    # huge but finite: still valid (the run reports what happens)
    scene_from_dict({"initial": {"displacement": [1e308, 0.0, 1e308], "velocity": [1e300]}})


def sweep_file(tmp_path, body, scene="[forcing]\namplitude = 72.0\nomega = 9.87\n"
               "[beam]\nmodes = 2\n[solver]\nmax_steps = 4000\nmax_impacts = 300\n"):
    return scene_file(tmp_path, scene + "[sweep]\n" + body, "sweep.toml")


def test_sweep_range_that_overflows_is_rejected_silently(tmp_path):
    # was RuntimeWarning (overflow in subtract) and "forcing.amplitude = nan" for point 0
    path = sweep_file(tmp_path, 'parameter = "forcing.amplitude"\nstart = -1e308\nstop = 1e308\nnum = 3\n')
    expect_error(load_sweep, path, f"{path}: sweep.stop = 1e+308: stop - start overflows")


def test_sweep_grid_point_count_is_bounded(tmp_path):
    # 20000 x 20 points took 20 s to validate; 10^4 x 10^4 would have taken hours
    path = sweep_file(tmp_path, 'parameter = "forcing.amplitude"\nstart = 0\nstop = 1\nnum = 10000\n'
                      '[sweep.grid]\nparameter = "forcing.x"\nstart = 0.1\nstop = 0.9\nnum = 10000\n')
    expect_error(load_sweep, path, f"{path}: sweep.grid.num = 10000: the grid has 10000 x 10000 = "
                 "100000000 points, more than 10000000")


def test_sweep_max_period_is_bounded(tmp_path):
    # was TypeError from netCDF (attribute max_period = 2**64) after the whole run, with
    # OUT.nc.parts left behind
    path = sweep_file(tmp_path, 'parameter = "forcing.amplitude"\nvalues = [60.0]\n'
                      f"max_period = {2**64}\n")
    expect_error(load_sweep, path, f"{path}: sweep.max_period = 18446744073709551616: must be "
                 "an integer <= 100000")


def test_sweep_integer_values_of_a_float_field_are_cleaned(tmp_path):
    # was "xarray cannot serialize arbitrary Python objects" (an object-dtype coordinate for
    # values = [10**30]) after the whole run, with OUT.nc.parts left behind
    path = sweep_file(tmp_path, f'parameter = "forcing.amplitude"\nvalues = [{10**30}, 72]\n'
                      "transient_periods = 1\nrecord_periods = 2\n")
    spec = load_sweep(path)
    assert spec.axes[0].values == (1e30, 72.0)
    assert all(type(v) is float for v in spec.axes[0].values)
    out = str(tmp_path / "out.nc")
    assert run_cli(["sweep", path, "-o", out, "--quiet"])[0] == 0
    assert sorted(os.listdir(tmp_path)) == ["out.nc", "sweep.toml"]
    path = sweep_file(tmp_path, f'parameter = "forcing.amplitude"\nvalues = [{10**400}]\n')
    expect_error(load_sweep, path, "sweep.values[0] = 10000...00 (401 digits): must be a finite number")


def test_plot_of_a_file_that_is_not_netcdf_is_one_line(tmp_path):
    # was a three-line message (xarray's "did not find a match ..." with two URLs)
    scene = scene_file(tmp_path, DESIGN_TEXT)
    code, out, err, _ = run_cli(["plot", scene, "-o", str(tmp_path / "f.png")])
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith(f"vibroimpact: error: {scene}: cannot open as netCDF")


def test_plot_of_a_damaged_netcdf_file_is_a_user_error(tmp_path):
    # was AttributeError "NetCDF: Can't open HDF5 attribute" with a traceback
    data = _sim_bytes()
    path = scene_file(tmp_path, mutate(data, [("replace", 0.5, b"[")]), "damaged.nc")
    code, out, err, _ = run_cli(["plot", path, "-o", str(tmp_path / "f.png")])
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "cannot open as netCDF" in err
    assert sorted(os.listdir(tmp_path)) == ["damaged.nc"]


def test_usage_error_with_a_line_break_is_one_line(tmp_path):
    code, out, err, _ = run_cli(["simulate", "s.toml", "-o", "o.nc", "--bogus\nflag"])
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "unrecognized arguments: --bogus flag" in err


def test_sampled_history_must_fit_in_memory():
    # was numpy's MemoryError ("Unable to allocate 74.5 GiB") with a traceback from the CLI:
    # 10^7 samples were allowed whatever the mode count
    with pytest.raises(ValueError, match=r"^output.sample_dt = 1e-06: .* = 1e\+07 samples x "
                                         r"2 beam.modes = 2e\+10 stored values exceeds 2e\+08"):
        scene_from_dict({"beam": {"modes": 1000}, "solver": {"t_end": 10.0},
                         "output": {"sample_dt": 1e-6}})
    scene_from_dict({"beam": {"modes": 10}, "solver": {"t_end": 10.0}, "output": {"sample_dt": 1e-6}})


# --------------------------------------------------------------------------- continuation files

from vibroimpact.continuation import CONTINUATION_KEYS, load_continuation  # noqa: E402

CONTINUATION_EXAMPLE = {
    "beam": {"modes": 2, "damping": 0.02}, "obstacle": {"restitution": 0.8},
    "forcing": {"amplitude": 72.0, "omega": PI2},
    "continuation": {"parameter": "forcing.omega", "start": 15.8, "stop": 16.2, "period": 1}}
CONTINUATION_PLAUSIBLE = {
    "parameter": SWEEP_PLAUSIBLE["parameter"],
    "start": SWEEP_PLAUSIBLE["start"], "stop": SWEEP_PLAUSIBLE["stop"],
    "period": st.one_of(st.integers(-1, 3), st.sampled_from(NASTY_INTS + [1.0, 2.5])),
    "step": st.one_of(unit(-1, 1), st.sampled_from(NASTY_FLOATS)),
    "max_points": st.one_of(st.integers(-1, 5), st.sampled_from(NASTY_INTS)),
    "state": st.one_of(st.lists(st.one_of(unit(-2, 2), st.sampled_from(NASTY_FLOATS)), max_size=5),
                       st.lists(st.lists(unit(-2, 2), max_size=3), max_size=3), bad_st),
    "switch": st.sampled_from(["period_doubling", "", "fold", "Period_Doubling", 1, True]),
}
assert set(CONTINUATION_PLAUSIBLE) == set(CONTINUATION_KEYS)
CONTINUATION_FIELDS = tuple(["continuation"] + [f"continuation.{k}" for k in CONTINUATION_KEYS])


@st.composite
def continuation_op(draw):
    kind = draw(st.sampled_from(["cont"] * 6 + ["del", "top", "scene", "scene"]))
    if kind == "cont":
        key = draw(st.sampled_from(CONTINUATION_KEYS + ("paramter", "a\nb", "")))
        value = draw(st.one_of(CONTINUATION_PLAUSIBLE[key], bad_st)
                     if key in CONTINUATION_PLAUSIBLE else bad_st)
        return ("cont", key, value)
    if kind == "del":
        return ("del", draw(st.sampled_from(CONTINUATION_KEYS + ("*",))), None)
    if kind == "top":
        key = draw(st.sampled_from(["scene", "continuation", "sweep", "extra", "a\nb"]))
        return ("top", key, draw(st.one_of(st.sampled_from(SCENE_REFS), bad_st)))
    return ("scene", None, draw(scene_op()))


@fuzz_settings(300, 8000)
@given(ops=st.lists(continuation_op(), max_size=3))
def test_fuzz_continuation_files(ops):
    """Every bad continuation file is one ValueError line naming its file and the field."""
    data = copy.deepcopy(CONTINUATION_EXAMPLE)
    names = []
    for kind, key, value in ops:
        if kind in ("cont", "del") and not isinstance(data.get("continuation"), dict):
            data["continuation"] = {}
        if kind == "cont":
            data["continuation"][key] = value
            names += [f"continuation.{key}", f"continuation.{key!r}"]
        elif kind == "del":
            if key == "*":
                data.pop("continuation")
            else:
                data["continuation"].pop(key, None)
        elif kind == "top":
            data[key] = value
            names += [key, repr(key)]
        else:
            data, more = apply_ops(data, [value])
            names += more
    with tempfile.TemporaryDirectory() as d:
        sweep_dir(d)
        path = write(os.path.join(d, "cont.toml"), toml_text(data))
        spec = load(load_continuation, path, names + list(CONTINUATION_FIELDS))
        if spec is not None:
            event("valid")
            assert spec.start != spec.stop and spec.period >= 1 and spec.max_points >= 2
            assert spec.switch in ("", "period_doubling")
