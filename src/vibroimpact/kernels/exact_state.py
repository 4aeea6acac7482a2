"""The named constants and state of the ``exact`` driver's phase machine (see exact.py).

Constants are built in Python (engine/closed_form.py) and read by name: ``Modes`` (flight.py),
``PackedSystem`` (stick.py) and the tuples below; from the first two ``run_exact`` derives
``Flight`` and ``StopSystem`` once per call.  Per-run
state is a set of small named tuples that phase functions take and return (never modify:
numba tuples are immutable); the arrays they point to (``Buffers``) are written in place, and
the phases add their tallies to ``Output.counters`` through the ``records`` indices.
"""

from collections import namedtuple

from ._jit import inline_kernel, kernel
from .flight import FlightBase, flight_state, forcing_phase
from .stick import stick_coordinates, stick_force, stick_propagate, stick_state

FLIGHT = 0        # a certified flight step from the accepted point
EVENT = 1         # the gap reached the stop at t_event: impact map, or a penalty contact begins
DECISION = 2      # on the stop with no normal velocity: held, or flying on
HELD = 3          # a certified step of the held beam
RELEASE = 4       # the contact force fell to zero at t_event: the held phase ends
CONTACT = 5       # a certified step of a penalty contact
EXIT = 6          # the penetration fell to zero at t_event: the contact ends

Stop = namedtuple("Stop", ["phi", "unit_velocity"])
"""The stop at x_i: the mode shapes phi_j(x_i) there and U = sum phi_j(x_i)^2 (over all the
scene's modes)."""

Law = namedtuple("Law", ["code", "restitution", "collocation", "penalty", "stiffness"])
"""The contact law: code (impact.LAW_CODES), R, the collocation velocity map ((0, 0) for the
impulse law), whether it is the penalty law (a contact phase instead of a map) and its K."""

Tolerances = namedtuple("Tolerances", ["penetration", "time_rtol", "chatter_velocity",
                                       "grazing_window", "scan_dt"])
"""The solver's penetration_tol, time_rtol, chatter_velocity_tol and grazing_window; scan_dt
> 0: fixed steps of that length with a sign test at their ends (the ``scan`` method)."""

Quadrature = namedtuple("Quadrature", ["nodes", "weights", "closed_form"])
"""The energy audit's Gauss-Legendre table: row n-1 holds n nodes and weights on [0, 1]
(without an audit the driver gets None in its place).  closed_form: flight segments in
closed form (audit.py), else by the quadrature too (the tests' cross-check)."""

Limits = namedtuple("Limits", ["t_start", "t_end", "t_record", "max_impacts", "max_steps"])
"""One driver call: from t_start to t_end, recording impacts at t >= t_record, stopping after
max_impacts impacts or max_steps steps (the audit's evaluations count as steps)."""

Output = namedtuple("Output", ["sample_times", "samples", "impacts", "sticks", "counters"])
"""What a driver call writes: samples (eta, eta') at sample_times, impact and sticking rows
(records.IMPACT_FIELDS, STICK_FIELDS) and the counters (records.COUNTER_NAMES)."""

Buffers = namedtuple("Buffers", ["base_eta", "base_deta", "eta", "deta", "trial_eta",
                                 "trial_deta", "scratch_eta", "scratch_deta", "map_work",
                                 "z_base", "z", "z_trial", "z_scratch"])
"""Working arrays of one call: the flight base, the accepted point (the state returned), the
trial point of a step (and the event state), scratch; the on-stop coordinates z at the held or
contact phase's start, at its accepted point, at its trial point, scratch."""

Point = namedtuple("Point", ["t", "gap", "rate", "step", "leaving", "decisions"])
"""The accepted point: time, g and g' there (flight), the last step's length, whether the
beam has just left the stop (g ~ 0 is then no root), contact decisions without progress."""

Held = namedtuple("Held", ["start", "force", "rate", "force_start", "reported_start"])
"""The held phase: its start, the contact force lam and lam' at the accepted point, lam at the
start, and the start as reported (the accumulation point of the bounces when known)."""

Contact = namedtuple("Contact", ["start", "depth", "rate", "deepest", "velocity", "energy"])
"""A penalty contact: its start, the penetration g and g' at the accepted point, the largest
penetration so far, the velocity and energy it began with."""

Bounces = namedtuple("Bounces", ["last", "before"])
"""Times of the last two impacts (where chattering bounces accumulate)."""

Audit = namedtuple("Audit", ["on", "done", "evaluations", "work", "damped"])
"""The energy audit: still on, integrated up to ``done``, its evaluations so far, the work of
the force and the energy dissipated by damping."""


@inline_kernel
def set_flight_base(t, eta, deta, base_eta, base_deta, forcing_omega):
    """(eta, deta) at t becomes the flight base."""
    for j in range(eta.shape[0]):
        base_eta[j] = eta[j]
        base_deta[j] = deta[j]
    return FlightBase(t, forcing_phase(forcing_omega, t), base_eta, base_deta)


@inline_kernel
def enter_stop_phase(t, system, buf):
    """Start the held or contact phase at t from the accepted point (buf.eta, buf.deta): its
    coordinates into z_base and z; returns its output lam and lam' there."""
    stick_coordinates(buf.eta, buf.deta, system, buf.z_base)
    for q in range(buf.z_base.shape[0]):
        buf.z[q] = buf.z_base[q]
    return stick_force(t, buf.z_base, system)


@kernel
def on_stop_state(t, base, flight, system, t_start, z_base, z_work, eta_out, deta_out):
    """Full state at t while held or in contact since t_start: free modes fly from the flight
    base, touching ones from z_base (z_work: scratch)."""
    flight_state(t - base.t, base.phase, base.eta, base.deta, flight, eta_out, deta_out)
    stick_propagate(t - t_start, t_start, z_base, system, z_work)
    stick_state(z_work, system, eta_out, deta_out)
