"""The compile notice: said on stderr (and on the ``vibroimpact`` logger) when the kernels are
compiled, with the seconds it took; nothing at all when they are loaded from numba's cache,
nothing with ``--quiet``.  One cold compile for the whole file (a fresh NUMBA_CACHE_DIR);
the Python-side checks compile a two-line uncached probe that claims a vibroimpact module."""

import io
import logging
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
CLI = "import sys; from vibroimpact.cli import main; sys.exit(main(sys.argv[1:]))"
PROBE = """
import logging, sys
import numba
import vibroimpact.kernels                    # installs the notice
{setup}
space = {{"__name__": "vibroimpact.kernels.probe"}}
exec("def probe(x):\\n    return x + 1.0\\n", space)
print(numba.njit(space["probe"])(1.0))
"""


def _env(cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    env["PYTHONPATH"] = os.pathsep.join([str(SRC)] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def _run(args, cwd, cache_dir):
    start = time.perf_counter()
    done = subprocess.run([sys.executable, *args], cwd=cwd, env=_env(cache_dir),
                          capture_output=True, text=True, timeout=600)
    return done, time.perf_counter() - start


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same simulate three times on one fresh cache: cold, cached, cached with --quiet."""
    work = tmp_path_factory.mktemp("notice")
    cache = work / "numba-cache"
    sim = ["-c", CLI, "simulate", "free_vibration", "--t-end", "0.05", "-o", "free.nc"]
    cold = _run(sim, work, cache)
    warm = _run(sim, work, cache)
    quiet = _run(sim + ["--quiet"], work, cache)
    return dict(cold=cold, warm=warm, quiet=quiet, cache=cache)


def test_a_cold_run_says_what_it_compiles_where_and_how_long(runs):
    done, wall = runs["cold"]
    assert done.returncode == 0, done.stderr
    assert "wrote free.nc" in done.stdout
    err = done.stderr
    assert "compiling the exact-method kernels (exact, scan), once; cached in " in err
    assert str(runs["cache"]) in err
    finished = re.findall(r"vibroimpact: compiled the exact-method kernels \(exact, scan\) "
                          r"in (\d+\.\d) s\n", err)
    assert len(finished) == 1, err                # once, not per kernel it pulls in
    assert 1.0 < float(finished[0]) < wall
    assert list((runs["cache"]).rglob("exact*.nbi")), "the kernels were not cached"


def test_a_cached_run_says_nothing_at_all(runs):
    done, wall = runs["warm"]
    assert done.returncode == 0
    assert done.stderr == ""
    assert "wrote free.nc" in done.stdout
    assert wall < runs["cold"][1] / 2             # it did load instead of compiling


def test_quiet_prints_nothing(runs):
    done, _ = runs["quiet"]
    assert done.returncode == 0
    assert (done.stdout, done.stderr) == ("", "")


def test_quiet_silences_a_compile_and_the_cli_wires_it(tmp_path):
    quiet = subprocess.run([sys.executable, "-c", PROBE.format(
        setup="from vibroimpact.compiling import show_on_stderr; show_on_stderr(False)")],
        env=_env(tmp_path), capture_output=True, text=True, timeout=300)
    shown = subprocess.run([sys.executable, "-c", PROBE.format(
        setup="from vibroimpact.compiling import show_on_stderr; show_on_stderr(True)")],
        env=_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert (quiet.returncode, quiet.stdout, quiet.stderr) == (0, "2.0\n", "")
    assert "vibroimpact: compiling the kernel probe, not cached" in shown.stderr
    assert re.search(r"vibroimpact: compiled the kernel probe in \d+\.\d s\n$", shown.stderr)

    from vibroimpact.cli import main
    from vibroimpact.compiling import Spinner, logger

    for flags, wanted in (([], Spinner), (["--quiet"], logging.NullHandler)):
        main(["simulate", str(tmp_path / "missing.toml"), "-o", str(tmp_path / "x.nc"), *flags])
        assert [type(h) for h in logger.handlers] == [wanted]


def test_a_python_user_sees_the_warning_and_gets_log_records(tmp_path):
    plain = subprocess.run([sys.executable, "-c", PROBE.format(setup="")], env=_env(tmp_path),
                           capture_output=True, text=True, timeout=300)
    assert plain.returncode == 0
    # logging.lastResort: the WARNING, as a Python user who configured nothing sees it
    assert plain.stderr == "compiling the kernel probe, not cached: again in every new process\n"
    setup = ("records = []\n"
             "class Keep(logging.Handler):\n"
             "    def emit(self, r): records.append(r)\n"
             "logging.getLogger('vibroimpact').addHandler(Keep())\n"
             "logging.getLogger('vibroimpact').setLevel(logging.INFO)\n"
             "import atexit\n"
             "atexit.register(lambda: print([(r.name, r.levelname, r.compile, r.getMessage())"
             " for r in records]))")
    kept = subprocess.run([sys.executable, "-c", PROBE.format(setup=setup)], env=_env(tmp_path),
                          capture_output=True, text=True, timeout=300)
    assert kept.returncode == 0, kept.stderr
    start = ("vibroimpact.compiling", "WARNING", "start",
             "compiling the kernel probe, not cached: again in every new process")
    assert repr(start) in kept.stdout
    assert re.search(r"\('vibroimpact.compiling', 'INFO', 'end', "
                     r"'compiled the kernel probe in \d+\.\d s'\)", kept.stdout)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _record(stage, message):
    record = logging.LogRecord("vibroimpact.compiling", logging.INFO, __file__, 0, message,
                               None, None)
    record.compile = stage
    return record


def test_the_spinner_counts_seconds_on_a_terminal_and_ends_with_one_line():
    from vibroimpact.compiling import REFRESH_S, Spinner

    terminal = _Terminal()
    spinner = Spinner(terminal)
    spinner.handle(_record("start", "compiling the things"))
    time.sleep(1.0 + 2.5 * REFRESH_S)
    spinner.handle(_record("end", "compiled the things in 1.2 s"))
    frames = terminal.getvalue().split("\r")
    counts = [f for f in frames if f.startswith("vibroimpact: compiling the things: ")]
    assert len(counts) >= 3                       # the first draw and >= 2 redraws
    assert "vibroimpact: compiling the things: 1 s" in counts
    assert terminal.getvalue().endswith("vibroimpact: compiled the things in 1.2 s\n")


def test_a_log_file_gets_the_notice_once_without_redraws():
    from vibroimpact.compiling import REFRESH_S, Spinner

    log = io.StringIO()
    spinner = Spinner(log)
    spinner.handle(_record("start", "compiling the things"))
    time.sleep(3 * REFRESH_S)
    spinner.handle(_record("end", "compiled the things in 1.5 s"))
    text = log.getvalue()
    assert text == ("vibroimpact: compiling the things ...\n"
                    "vibroimpact: compiled the things in 1.5 s\n")     # two plain lines, no redraw


def test_alongside_starts_a_second_process_on_a_compile_only(tmp_path, caplog):
    """``compile_alongside`` runs its task in another process when the block compiles a
    function of the trigger's modules (an uncached probe here), says so once, and waits for
    it; a block that compiles nothing, or only other modules' functions, starts nothing."""
    import numba

    from vibroimpact.compiling import compile_alongside

    quiet, done = tmp_path / "quiet.txt", tmp_path / "done.txt"
    space = {"__name__": "vibroimpact.kernels.probe"}
    exec("def twin(x):\n    return x * 2.0\n", space)
    with compile_alongside(quiet.write_text, ("ran",), "the probe's twin"):
        sum(range(10))
    with compile_alongside(quiet.write_text, ("ran",), "the probe's twin",
                           trigger="vibroimpact.kernels.exact"):
        numba.njit(space["twin"])(1.0)              # a compile, but not of the trigger's
    assert not quiet.exists()
    with caplog.at_level(logging.WARNING, logger="vibroimpact.compiling"):
        with compile_alongside(done.write_text, ("ran",), "the probe's twin",
                               trigger="vibroimpact.kernels.probe"):
            assert numba.njit(space["twin"])(2.0) == 4.0
            numba.njit(space["twin"])(3.0)               # a second compile: no second process
    assert done.read_text() == "ran"                     # written by the other process, waited for
    said = [r.getMessage() for r in caplog.records if getattr(r, "compile", "") == "alongside"]
    assert said == ["compiling the probe's twin alongside, in a second process"]
