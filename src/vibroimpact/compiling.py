"""Say so when numba compiles the kernels instead of loading them from its on-disk cache.

A first run on a fresh machine (or after the kernel sources changed) compiles for 40-60 s
before anything else happens; a cached run loads the machine code in well under a second.
Numba broadcasts ``"numba:compile"`` (``numba.core.event``, a documented API) only after
the dispatcher found no usable cache entry -- a cache load fires only
``"numba:compiler_lock"`` -- so listening to it tells a real compile from a cache load with
no guessing and costs nothing on a cached run.

The notice is a log record on the ``vibroimpact.compiling`` logger (a child of
``vibroimpact``): ``WARNING`` when a compile starts, because that is the level Python's
``logging.lastResort`` handler prints, so a plain Python user who configured nothing sees
"compiling ..." on stderr -- once per kernel family, and never on a cached run, so it is a
warning of a one-off delay, not noise.  ``INFO`` when it ends, with the seconds it took.
The command line shows both through ``show_on_stderr``: a spinner with the elapsed seconds
while the compile runs, then one line.

``compile_alongside`` uses the same event to compile a second kernel family in a second
process while the first compiles, on a cold cache only (a sweep with stability: the exact
driver and the tangent kernels at once, on two cores).
"""

from __future__ import annotations

import contextlib
import logging
import pickle
import subprocess
import sys
import threading
import time

from numba.core import event
from tqdm import tqdm

logger = logging.getLogger("vibroimpact.compiling")

FAMILIES = {
    "vibroimpact.kernels.exact": "the exact-method kernels (exact, scan)",
    "vibroimpact.kernels.integrate": "the integrator kernels (rk4, dopri5)",
}
"""Module of a driver -> how the notice names what is compiled (other kernels: by name)."""

REFRESH_S = 0.5
"""How often the spinner redraws its elapsed seconds."""


def _what(dispatcher) -> str:
    function = dispatcher.py_func
    return FAMILIES.get(function.__module__, f"the kernel {function.__qualname__}")


def _cache_note(dispatcher) -> str:
    """Where the compiled code will be kept, as the notice says it."""
    try:
        folder = dispatcher.stats.cache_path
    except AttributeError:        # another numba: the folder is not told
        return "once; kept in numba's cache"
    if folder is None:            # a function compiled without cache=True
        return "not cached: again in every new process"
    return f"once; cached in {folder}"


class _CompileListener(event.Listener):
    """Logs the outermost compile of a vibroimpact kernel (the helpers it compiles on the
    way are part of it).  Numba compiles under one global lock, so one depth counter does."""

    def __init__(self):
        self.depth = 0
        self.current = None          # (what, start time) of the compile being reported

    def on_start(self, ev):
        self.depth += 1
        dispatcher = ev.data["dispatcher"]
        if self.depth == 1 and dispatcher.py_func.__module__.startswith("vibroimpact."):
            what = _what(dispatcher)
            self.current = (what, time.perf_counter())
            logger.warning("compiling %s, %s", what, _cache_note(dispatcher),
                           extra={"compile": "start"})

    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0 and self.current is not None:
            what, start = self.current
            self.current = None
            seconds = time.perf_counter() - start
            logger.info("compiled %s in %.1f s", what, seconds,
                        extra={"compile": "end", "seconds": seconds})


_LISTENER = _CompileListener()
_INSTALLED = []


def install_notice() -> None:
    """Listen to numba's compile events (idempotent; ``vibroimpact.kernels`` calls it on import,
    before any kernel can be compiled)."""
    if not _INSTALLED:
        event.register("numba:compile", _LISTENER)
        _INSTALLED.append(_LISTENER)


class Spinner(logging.Handler):
    """Shows a compile on ``stream`` (default: stderr) while it runs: its notice and the
    seconds elapsed (a tqdm line below any progress bar, redrawn every REFRESH_S on a
    terminal; a log file gets the notice once), then the line saying it is done."""

    def __init__(self, stream=None):
        super().__init__(logging.INFO)
        self.stream = stream
        self._bar = None
        self._stop = threading.Event()
        self._thread = None

    def emit(self, record):
        stage = getattr(record, "compile", None)
        if stage == "start":
            self._start(record.getMessage())
        elif stage == "end":
            self._finish(record.getMessage())
        elif stage == "alongside":           # a line above the running compile's spinner
            tqdm.write(f"vibroimpact: {record.getMessage()}", file=self.stream or sys.stderr)

    def _start(self, message):
        self._finish(None)
        stream = self.stream or sys.stderr
        if not stream.isatty():             # a log or a pipe: the notice once, as a line
            stream.write(f"vibroimpact: {message} ...\n")
            stream.flush()
            return
        self._bar = tqdm(total=None, file=stream, leave=False, dynamic_ncols=True,
                         bar_format="vibroimpact: {desc}: {elapsed_s:.0f} s", desc=message)
        self._stop.clear()
        self._thread = threading.Thread(target=self._tick, args=(self._bar,), daemon=True)
        self._thread.start()

    def _tick(self, bar):
        while not self._stop.wait(REFRESH_S):
            bar.refresh()

    def _finish(self, message):
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if message is not None:
            tqdm.write(f"vibroimpact: {message}", file=self.stream or sys.stderr)


def show_on_stderr(enabled: bool) -> None:
    """The command line's notice: a ``Spinner`` (``enabled``) or nothing at all (``--quiet``;
    the null handler also keeps ``lastResort`` quiet).  Replaces an earlier call's handler."""
    for handler in list(logger.handlers):
        if isinstance(handler, (Spinner, logging.NullHandler)):
            logger.removeHandler(handler)
    logger.addHandler(Spinner() if enabled else logging.NullHandler())
    logger.setLevel(logging.INFO)


class _Alongside(event.Listener):
    """Starts ``task(*args)`` in a second Python process at the first compile it hears of a
    function of a module named ``trigger...`` (a cold cache), once; ``join`` waits for it."""

    def __init__(self, task, args, what, trigger):
        self.task = task
        self.args = args
        self.what = what
        self.trigger = trigger
        self.process = None

    def on_start(self, ev):
        if (self.process is not None
                or not ev.data["dispatcher"].py_func.__module__.startswith(self.trigger)):
            return
        logger.warning("compiling %s alongside, in a second process", self.what,
                       extra={"compile": "alongside"})
        self.process = subprocess.Popen(
            [sys.executable, "-c", "import pickle, sys; f, a = pickle.load(sys.stdin.buffer); f(*a)"],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            self.process.stdin.write(pickle.dumps((self.task, self.args)))
            self.process.stdin.close()
        except OSError:           # it died at once: the caller compiles that work itself
            pass

    def on_end(self, ev):
        pass

    def join(self):
        if self.process is not None:
            self.process.wait()


@contextlib.contextmanager
def compile_alongside(task, args, what, trigger="vibroimpact."):
    """While the block runs, if it compiles a function of a module named ``trigger...``
    (numba found no cached code for it), run ``task(*args)`` (a module-level function, its
    arguments picklable) in a second Python process, so that two kernel families compile on
    two cores at once; the block's end waits for it.  Numba writes its cache files whole (a temporary file, then a rename), so what
    both compile is cached once either way.  With a warm cache nothing is started, and if the
    second process fails, the caller's own later call of the same work compiles it."""
    listener = _Alongside(task, args, what, trigger)
    event.register("numba:compile", listener)
    try:
        yield
    finally:
        event.unregister("numba:compile", listener)
        listener.join()
