"""Every command and Python block of the README runs, as written, at small sizes.

Shell blocks are split at ``&&``; installs (venv, pip) are what CI itself runs, cluster
commands need a cluster, and the test command would recurse, so those are skipped and
listed in SKIPPED (a ``--scheduler`` address is replaced by ``--dask-local 1``).
``vibroimpact`` commands run through ``vibroimpact.cli.main`` in a
scratch directory holding a copy of the shipped examples as ``sweeps/`` whose sweep sizes are
cut down (fewer points and periods, one repeat); an example's name in a command stands for
its cut-down copy; ``reproduce`` gets ``--quick``.  Python blocks are run
with ``exec`` in the same directory, in order, sharing a namespace.
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vibroimpact import examples

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SKIPPED = ("python3 -m venv", ".venv/bin/pip", "pip install", "dask ", ".venv/bin/python -m pytest",
           "python -m pytest", "PYTHONPATH=src python benchmarks/")
SHRINK = [(r"(?m)^num = \d+", "num = 6"), (r"(?m)^transient_periods = \d+", "transient_periods = 10"),
          (r"(?m)^record_periods = \d+", "record_periods = 6"), (r"(?m)^repeats = \d+", "repeats = 1"),
          (r"(?m)^error_samples = \d+", "error_samples = 50"),
          (r"(?m)^modes = \[[\d, ]+\]", "modes = [1, 2]"), (r"(?m)^t_end = [\d.e+-]+", "t_end = 0.5")]


def blocks(language):
    text = README.read_text()
    return [m.group(2) for m in re.finditer(r"```(\w+)\n(.*?)```", text, re.S)
            if m.group(1) == language]


def shell_commands():
    """Commands in order; a heredoc ``cat > FILE <<'END'`` ... ``END`` becomes ("write", FILE, text)."""
    cmds = []
    for block in blocks("bash"):
        lines = iter(block.splitlines())
        for line in lines:
            heredoc = re.match(r"cat > (\S+) <<'(\w+)'$", line.strip())
            if heredoc:
                body = []
                for inner in lines:
                    if inner.strip() == heredoc.group(2):
                        break
                    body.append(inner)
                cmds.append(("write", heredoc.group(1), "\n".join(body) + "\n"))
                continue
            line = line.split(" #")[0].strip()
            if not line:
                continue
            for part in line.split("&&"):
                part = part.strip()
                if part and not part.startswith(SKIPPED):
                    cmds.append(part)
    return cmds


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    work = tmp_path_factory.mktemp("readme")
    shutil.copytree(ROOT / "src" / "vibroimpact" / "examples", work / "sweeps",
                    ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    for path in (work / "sweeps").rglob("*.toml"):
        text = path.read_text()
        if "[sweep]" in text:
            for pattern, repl in SHRINK:
                text = re.sub(pattern, repl, text)
            path.write_text(text)
    return work


def _shrunk(arg, workdir):
    """A shipped example's name stands for its cut-down copy in the scratch ``sweeps/``."""
    copy = workdir / "sweeps" / f"{arg}.toml"
    return str(copy) if arg in examples.names() and copy.is_file() else arg


def test_readme_has_the_two_commands_of_a_fresh_start():
    bash = blocks("bash")
    assert any("pip install" in b and "vibroimpact sweep" in b and "vibroimpact plot" in b for b in bash)
    assert any("pip install" in b and "pytest" in b for b in bash)


def test_every_readme_command_runs(workdir):
    cmds = shell_commands()
    assert cmds, "no commands found in the README"
    for cmd in cmds:
        if isinstance(cmd, tuple):
            (workdir / cmd[1]).write_text(cmd[2])
            continue
        argv = shlex.split(cmd)
        exe = argv[0]
        assert exe in ("vibroimpact", ".venv/bin/vibroimpact"), f"unexpected README command: {cmd}"
        args = [_shrunk(a, workdir) for a in argv[1:]]
        if args and args[0] == "reproduce" and "--quick" not in args:
            args.append("--quick")
        if "--scheduler" in args:        # the cluster of the README: a local one stands in
            i = args.index("--scheduler")
            args[i:i + 2] = ["--dask-local", "1"]
        run = subprocess.run([sys.executable, "-c", "import sys; from vibroimpact.cli import main; "
                              "sys.exit(main(sys.argv[1:]))", *args],
                             cwd=workdir, capture_output=True, text=True, timeout=600,
                             env={**os.environ, "MPLBACKEND": "Agg"})
        assert run.returncode == 0, f"README command failed: {cmd}\n{run.stderr[-2000:]}"


def test_every_readme_python_block_runs(workdir, monkeypatch):
    monkeypatch.chdir(workdir)
    namespace = {}
    code = blocks("python")
    assert code, "no Python blocks found in the README"
    for block in code:
        exec(compile(block, "README.md", "exec"), namespace)
