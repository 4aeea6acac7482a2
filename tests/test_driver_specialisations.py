"""The exact driver compiles only what a scene needs: its law's phases, and the energy audit
only when it is on (kernels/exact.py, "one source, a few specialisations").

One fresh process with an empty numba cache compiles the driver twice, with the audit off (what
sweeps run): for the impulse law and for the penalty law.  From each specialisation's typed IR
(available right after a compile, not from the cache) it reports which of the driver's phase
functions have statements there (they are inlined, so their source lines show), and which of
the audit's compiled kernels were compiled at all.  Each law's phases are the other law's
positive control: the same probe that finds them absent finds them present."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PROBE = """
import inspect, json
import numpy as np
import vibroimpact as vi
from vibroimpact import examples
from vibroimpact.engine import prepare, run
from vibroimpact.kernels import audit, exact
from vibroimpact.kernels.exact import run_exact

PHASES = ["impact", "decide_contact", "held_step", "release",
          "enter_contact", "contact_step", "leave_contact", "audit_to"]
AUDIT_KERNELS = ["audit_segment", "flight_audit", "stop_audit", "flight_table", "_stop_table",
                 "_segment_power"]
spans = {}
for name in PHASES:
    f = getattr(exact, name).py_func
    lines, start = inspect.getsourcelines(f)
    spans[name] = (inspect.getsourcefile(f), start + 1, start + len(lines))   # body, not def

report = []
for scene_name in ("forced_resonance", "paper/forced_penalty"):
    scene = vi.load_scene(examples.path(scene_name + ".toml"))
    before = set(run_exact.overloads)
    run(prepare(scene), scene, 1e-3, sample_times=np.zeros(1), energy_audit=False)
    (sig,) = set(run_exact.overloads) - before
    blocks = run_exact.overloads[sig].type_annotation.blocks
    found = set()
    for block in blocks.values():
        for stmt in block.body:
            for name, (path, lo, hi) in spans.items():
                if stmt.loc.filename == path and lo <= stmt.loc.line <= hi:
                    found.add(name)
    report.append({"scene": scene_name, "args": [str(a) for a in sig],
                   "phases": sorted(found),
                   "audit_kernels": sorted(k for k in AUDIT_KERNELS
                                           if getattr(audit, k).signatures),
                   "signatures": len(run_exact.signatures)})
print(json.dumps(report))
"""


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    cache = tmp_path_factory.mktemp("specialisations")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    env["PYTHONPATH"] = os.pathsep.join([str(SRC)] + [p for p in [env.get("PYTHONPATH")] if p])
    done = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=cache,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    impulse, penalty = json.loads(done.stdout.strip().splitlines()[-1])
    return impulse, penalty


def test_each_law_gets_its_own_specialisation_chosen_by_argument_type(compiled):
    impulse, penalty = compiled
    # run_exact(modes, packed_held, packed_contact, stop, law, tol, quad, ...)
    assert impulse["args"][1] != "none" and impulse["args"][2] == "none"
    assert penalty["args"][1] == "none" and penalty["args"][2] != "none"
    assert impulse["args"][6] == penalty["args"][6] == "none"          # audit off
    assert (impulse["signatures"], penalty["signatures"]) == (1, 2)


def test_the_impact_laws_compile_no_penalty_phase_and_no_audit(compiled):
    impulse, _ = compiled
    assert impulse["phases"] == ["decide_contact", "held_step", "impact", "release"]
    assert impulse["audit_kernels"] == []


def test_the_penalty_law_compiles_no_held_phase_and_no_audit(compiled):
    _, penalty = compiled
    assert penalty["phases"] == ["contact_step", "enter_contact", "leave_contact"]
    assert penalty["audit_kernels"] == []
