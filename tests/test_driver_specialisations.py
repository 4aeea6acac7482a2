"""The exact driver compiles only what a scene needs: its law's phases, and the energy audit
only when it is on (kernels/exact.py, "one source, a few specialisations").

One fresh process with an empty numba cache compiles the driver once, for the impulse law with
the audit off (what sweeps run).  From that specialisation's typed IR (available right after a
compile, not from the cache) it reports which of the driver's phase functions have statements
there (they are inlined, so their source lines show), and which of the audit's compiled
kernels were compiled at all.  The impulse law's own phases are the positive control: the same
probe that finds the penalty phases absent finds them present.  (One law only: each cold
compile of the driver costs the suite ~35 s; the penalty law's specialisation is the same
mechanism on the other argument.)"""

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
for scene_name in ("forced_resonance",):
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
    (impulse,) = json.loads(done.stdout.strip().splitlines()[-1])
    return impulse


def test_the_impulse_law_gets_its_own_specialisation_chosen_by_argument_type(compiled):
    # run_exact(modes, packed_held, packed_contact, stop, law, tol, quad, ...)
    args = compiled["args"]
    assert args[1] != "none" and args[2] == "none"
    assert args[6] == "none"                     # audit off
    assert compiled["signatures"] == 1


def test_the_impact_laws_compile_no_penalty_phase_and_no_audit(compiled):
    assert compiled["phases"] == ["decide_contact", "held_step", "impact", "release"]
    assert compiled["audit_kernels"] == []
