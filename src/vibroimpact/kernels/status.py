"""Integer status codes returned by compiled kernels, and their names.

Kernels never raise: one bad point must not kill a sweep.  ``CAPACITY`` is internal (the
caller grows the output arrays and resumes); the others end a run and reach the user as the
``status`` attribute of the Dataset.
"""

OK = 0
CHATTER = 1
MAX_IMPACTS = 2
CAPACITY = 3
MAX_STEPS = 4
NONFINITE = 5
ROOT_FAILED = 6

NAMES = {
    OK: "ok",
    CHATTER: "chatter",
    MAX_IMPACTS: "max_impacts",
    CAPACITY: "capacity",
    MAX_STEPS: "max_steps",
    NONFINITE: "nonfinite",
    ROOT_FAILED: "root_failed",
}

MESSAGES = {
    OK: "reached t_end",
    CHATTER: (
        "contact could not be resolved: the beam re-entered the stop repeatedly at one instant "
        "although the contact force would not hold it; the run stops at that time"
    ),
    MAX_IMPACTS: "stopped after solver.max_impacts impacts; raise it to go on",
    MAX_STEPS: "stopped after solver.max_steps steps; raise it to go on",
    NONFINITE: "the state became non-finite (inf or nan); check the scene's magnitudes",
    ROOT_FAILED: "impact-time refinement did not converge",
}
