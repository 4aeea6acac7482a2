"""Parametric sweeps: sweep files -> chunks of points -> joblib/Dask -> one xarray.Dataset.

This docstring is the reference of the sweep file.  The package: ``spec.py`` (what every
sweep file has), ``bifurcation.py`` and ``timing.py`` (each kind's spec and point scenes),
``kinds.py`` (the kind decided once: parse, plan, compute, dataset), ``planning.py``,
``points.py`` (bifurcation points, orbit classification), ``cases.py`` (timing cases),
``backends.py``, ``checkpoints.py``, ``datasets.py`` and ``driver.py`` (``run_sweep``).

A sweep file is TOML.  The base scene is either a scene file (``scene = "file.toml"``, a path
relative to the sweep file) or inline scene tables (``[beam]``, ``[obstacle]``, ``[forcing]``,
``[initial]``, ``[solver]``, ``[output]``; absent tables mean the scene defaults), never both.
``kind`` selects the sweep: ``"bifurcation"`` (the default) or ``"timing"``.

Bifurcation sweeps::

    scene = "forced.toml"
    [sweep]
    parameter = "forcing.omega"   # dotted path into the scene (any scalar field)
    start = 5.0                   # start/stop/num: num evenly spaced values, stop included
    stop = 40.0
    num = 400                     # or values = [...] (numbers, or strings for e.g. obstacle.law)
    continuation = "none"         # "none" | "up" | "down" | "both"
    transient_periods = 200       # forcing periods simulated before recording
    record_periods = 50           # stroboscopic samples recorded per point
    max_period = 32               # longest orbit period looked for (default 32)
    tolerance = 1e-6              # period detection, relative (see classify_orbit)
    chunks = 64                   # optional: work chunks ("none"; default 8 per worker, <= 4096 points) or segments per chain
    stability = true              # Floquet multipliers and Lyapunov exponents (default true)
    [sweep.grid]                  # optional second parameter: a 2-D grid
    parameter = "forcing.amplitude"
    values = [60.0, 72.0]         # or start/stop/num

Every point runs from t = 0 to t = (transient_periods + record_periods) * 2 pi/omega, so
it ends at forcing phase zero; ``solver.t_end`` of the scene is not used.  The state is
sampled at t = k 2 pi/omega, k = transient_periods ... transient_periods + record_periods - 1
(the ``period`` coordinate holds k).  Integer fields (``beam.modes``, ``solver.max_impacts``)
accept start/stop/num only when every value is a whole number.

Continuation: ``"none"``: every point starts from the scene's initial state.  ``"up"``
(``"down"``): the points are visited in increasing (decreasing) order of the parameter and
each starts from its neighbour's final state, at forcing phase zero with the clock restarted
at t = 0.  If the neighbour stopped early (e.g. ``chatter``) its last stroboscopic sample is
used instead (also at phase zero); if it has none, the state the neighbour started from.
``"both"`` runs both chains and adds a ``direction`` dimension (``"up"``, ``"down"``).  With
a grid, each value of the second parameter is a separate chain along the first.

Stability (``stability = true``, the default; ``false`` leaves these variables out and costs
nothing): every point with a detected orbit (``orbit_period`` p > 0, status ok) gets the
eigenvalues of the exact Jacobian of its p-period stroboscopic map over the simulated
(coupled) modes, taken over the last p recorded periods (``engine.stability``; exact method,
impulse, collocation and linear penalty laws; NaN with ``stability_message`` elsewhere, e.g.
sticking, an impact at near-zero velocity, rk4/dopri5): ``multiplier_abs``,
``multiplier_arg`` on the dimension ``multiplier`` (largest modulus first, NaN-padded to
2 x the largest ``beam.modes``), ``max_multiplier``, ``stable`` (flags: every coupled
|mu| < 1 - 1e-9; ``unknown`` without multipliers), and the closed-form multipliers of the
modes left out of the simulation, ``uncoupled_multiplier_abs``/``_arg`` (e^{(-zeta omega +-
i omega_d) p T}, in mode order).  Every point gets ``lyapunov_max`` (per unit time): ln|mu_max|
/ (p T) on periodic points, elsewhere a finite-time estimate from one tangent vector carried
over the recorded periods, renormalised every period; ``lyapunov_method`` says which.

Timing sweeps (``kind = "timing"``: the paper's Fig. 13 and work-precision studies)::

    kind = "timing"
    scene = "forced.toml"
    [sweep]
    laws = ["impulse", "penalty"]   # default: every law the base scene can run
                                    # (collocation needs obstacle.points for each mode count);
                                    # skipped ones are named in the attribute ``skipped``
    methods = ["exact", "dopri5"]   # default: every method runnable from the
                                    # base scene (rk4/scan need solver.dt: skipped without it)
    modes = [1, 2, 3]               # beam.modes values
    repeats = 5                     # timed runs per case (wall_time_median = their median)
    error_samples = 1000            # times in [0, t_end] where w(x_i) is compared with exact
    [sweep.settings]                # optional solver overrides per method; at most one key
                                    # per method may be a list: that method's ladder
    dopri5 = { rtol = [1e-4, 1e-6, 1e-8], atol = 1e-14 }
    rk4 = { dt = [2e-3, 1e-3, 5e-4] }

A case is (law, method, modes, setting): ``setting`` is the rung of the method's ladder
(length L = the longest ladder, 1 without ladders; a method with a shorter ladder, or none,
has NaN / status ``no_setting`` beyond its own rungs).  ``setting_name(method)`` is the
ladder's solver key ("" without one), ``setting_value(method, setting)`` its value and
``solver_settings(method, setting)`` every override of the rung ("rtol=1e-06, atol=1e-14").
Settings may not change ``method`` or ``t_end``: every case runs the base scene's horizon.

Each (law, modes) pair is one unit of work: the ``exact`` reference (the base scene's solver
with method exact and the scalar overrides of ``settings.exact``, if any) is run once with
``error_samples`` samples, then every case once untimed (warm-up: compilation and caches;
it also gives the errors, ``impacts``, ``steps``, ``rejected_steps``) and ``repeats`` times
timed (``prepare`` + the run, no Dataset, no samples, no energy audit).  Errors against the
reference (NaN unless both runs reached t_end with status ok):

- ``error``: max |w(x_i, t) - w_exact(x_i, t)| over the ``error_samples`` times;
- ``impact_time_error``: for each exact impact the distance to the nearest impact of the case,
  max over the exact impacts (inf if the case has none and exact has some);
- ``missed_impacts``: exact impacts with no matching impact of the case, ``extra_impacts``:
  impacts of the case with no matching exact impact (matched: mutual nearest in time);
- ``state_error``: max over matched impacts (mutual nearest in time) of |v+ - v+_exact|
  divided by max |v-_exact| over the exact impacts;
- ``energy_error``: |E_final - E_final_exact| / max(E_initial, E_final_exact), where E is the
  modal energy plus the penalty spring's stored energy at t_end;
- ``error_floor``, ``impact_time_error_floor``, ``state_error_floor``, ``energy_error_floor``
  (dims law, modes): the same measures of exact against itself started from an initial state
  perturbed by a few ulps (``sweep.cases.FLOOR_NOTE``; max over two perturbations, untimed):
  below them a method's error cannot be measured on that scene.

Wall times are measured inside the worker; with ``--jobs 2`` on two cores the runs compete
with each other, so use ``--jobs 1`` for timings you report.

Driver: the points are grouped into units of work (one point, or one continuation chain) and
the units into chunks of about equal expected cost (cost ~ periods x T^2 x modes: low forcing
frequencies drive more impacts per unit time): at least 8 per worker, at most 4096 points
each.  Every point is computed the same way in any process and any chunk, so the dataset is
bit-identical for any ``jobs``, backend and chunking except ``wall_time``.  Continuation
chains are cut into segments of equal expected cost; a segment runs once the previous one of
its chain has handed on its state.  Only the parent process writes files.  With ``output``, a
bifurcation sweep creates that file at full size (every point ``not_run``, code -3) and writes
each chunk into it as it finishes (``stream.py``): the file is its own checkpoint, and
``resume=True`` computes just the points still ``not_run`` (after checking the file's
``fingerprint``: sha256 of the sweep file text, the resolved base scene and the package
version; a mismatch is an error, never a silent mix).  Timing sweeps, and sweeps run without
``output`` but with ``checkpoint_dir``, put each finished chunk in
``<dir>/chunk-NNNNNN.npz`` (temp file, then ``os.replace``) with ``fingerprint.json``.

Distributed: ``scheduler="tcp://host:8786"`` submits the same chunks to an existing cluster
(a few per worker ahead, gathered as they complete; every worker needs the same vibroimpact
version installed: ``pip install 'vibroimpact[dask]'`` there, then ``dask scheduler`` /
``dask worker ADDRESS --nthreads 1`` and ``vibroimpact sweep S.toml -o OUT.nc --scheduler
tcp://host:8786``); ``dask_local=N`` starts a local cluster of N single-threaded worker
processes.

A point that raises gets status ``error`` (code -1, message in ``message``), a point whose
state is not finite ``nonfinite``; either way the sweep goes on.
"""


from .bifurcation import CONTINUATIONS, GRID_KEYS, SWEEP_KEYS, BifurcationSpec, point_scene
from .cases import impact_errors
from .checkpoints import checkpoint_dir_for, sweep_fingerprint
from .datasets import TIMING_VARIABLES, write_sweep
from .driver import run_sweep
from .kinds import KINDS, SWEEP_KINDS, load_sweep, plan_chunks, sweep_from_dict
from .planning import Chunk
from .points import classify_orbit, simulate_point, strobe_times
from .spec import ERROR, NOT_RUN, STATUS_NAMES, Axis, SweepSpec
from .timing import (NO_SETTING, TIMING_KEYS, TIMING_STATUS_NAMES, MethodSettings, TimingSpec,
                     reference_scene, timing_scene)

__all__ = [
    "KINDS", "SWEEP_KINDS", "CONTINUATIONS", "SWEEP_KEYS", "GRID_KEYS", "TIMING_KEYS",
    "ERROR", "NOT_RUN", "STATUS_NAMES", "NO_SETTING", "TIMING_STATUS_NAMES", "TIMING_VARIABLES",
    "Axis", "SweepSpec", "BifurcationSpec", "TimingSpec", "MethodSettings", "Chunk",
    "load_sweep", "sweep_from_dict", "sweep_fingerprint", "point_scene", "timing_scene",
    "reference_scene", "strobe_times", "classify_orbit", "simulate_point", "impact_errors",
    "plan_chunks", "run_sweep", "write_sweep", "checkpoint_dir_for",
]
