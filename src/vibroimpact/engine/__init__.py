"""The engine: scene -> model -> compiled driver -> RunResult -> Dataset.

``prepare`` (model.py) builds the kernel inputs of a Scene once; ``run`` (runners.py) looks
the method up in one table and calls its runner (closed_form.py for exact/scan,
integrators.py for rk4/dopri5), both built on the resumable loop of drive.py;
``simulate`` adds the Dataset (dataset.py).  held.py and contact.py build the held-beam and
penalty-contact systems the closed-form driver propagates.  Sweeps call ``prepare``/``run``
directly and build no Dataset per point.  See docs/architecture.md.
"""

from .drive import INITIAL_IMPACT_CAPACITY, RunResult, drive
from .model import Model, PointModels, initial_modal_state, prepare
from .runners import RUNNERS, compile_kernels, run, simulate

__all__ = ["Model", "RunResult", "RUNNERS", "INITIAL_IMPACT_CAPACITY", "drive",
           "initial_modal_state", "PointModels", "prepare", "run", "simulate"]
