"""The one layout of what the drivers write: impact rows, sticking rows and run counters.

Both drivers (``exact.py``, ``integrate.py``) write through ``write_record``/``write_stick``
and the counter indices below; Python reads the same arrays by name (``IMPACT_COLUMNS``,
``STICK_COLUMNS``, ``COUNTER_NAMES``), never by column number.
"""

from ._jit import inline_kernel

IMPACT_FIELDS = ("impact_time", "velocity_before", "velocity_after",
                 "energy_before", "energy_after", "impulse",
                 "contact_duration", "max_penetration")    # the last two: penalty contacts
"""One row per impact (duration = depth = 0) or per penalty contact (its start, entry and
exit velocity and energy, impulse -K int g dt, duration and largest penetration)."""
N_IMPACT_FIELDS = len(IMPACT_FIELDS)
IMPACT_COLUMNS = {name: i for i, name in enumerate(IMPACT_FIELDS)}

STICK_FIELDS = ("stick_start", "stick_end", "stick_force_start", "stick_force_release")
"""One row per sticking interval (an interval still open at the end of a run has
stick_end = t_reached and a positive release force)."""
N_STICK_FIELDS = len(STICK_FIELDS)
STICK_COLUMNS = {name: i for i, name in enumerate(STICK_FIELDS)}

COUNTER_NAMES = (
    "t_reached", "impacts", "recorded", "samples", "sticks",
    "steps", "rejected_steps", "evaluations", "root_iterations", "graze_iterations",
    "min_impact_velocity", "grazing_margin",
    "energy_lost", "work_force", "energy_damped", "energy_stored",
)
"""The float64 counters a driver call returns; a driver writes those it measures and leaves
the others at ``COUNTER_DEFAULTS``."""
N_COUNTERS = len(COUNTER_NAMES)
COUNTER_DEFAULTS = tuple(float("inf") if name in ("min_impact_velocity", "grazing_margin")
                         else 0.0 for name in COUNTER_NAMES)

(T_REACHED, IMPACTS, RECORDED, SAMPLES, STICKS,
 STEPS, REJECTED_STEPS, EVALUATIONS, ROOT_ITERATIONS, GRAZE_ITERATIONS,
 MIN_IMPACT_VELOCITY, GRAZING_MARGIN,
 ENERGY_LOST, WORK_FORCE, ENERGY_DAMPED, ENERGY_STORED) = range(N_COUNTERS)


@inline_kernel
def write_record(impacts, row, t, v_before, v_after, e_before, e_after, impulse, duration,
                 depth):
    """One row of IMPACT_FIELDS."""
    impacts[row, 0] = t
    impacts[row, 1] = v_before
    impacts[row, 2] = v_after
    impacts[row, 3] = e_before
    impacts[row, 4] = e_after
    impacts[row, 5] = impulse
    impacts[row, 6] = duration
    impacts[row, 7] = depth


@inline_kernel
def write_stick(sticks, row, start, end, force_start, force_end):
    """One row of STICK_FIELDS."""
    sticks[row, 0] = start
    sticks[row, 1] = end
    sticks[row, 2] = force_start
    sticks[row, 3] = force_end
