"""Installed from a wheel, not only checked out: the wheel ships the examples (the paper's
scenes included), and from another folder ``reproduce``, ``examples`` and ``simulate NAME``
work with nothing but the installed package.

The wheel goes into a fresh venv that sees this interpreter's site-packages through a
``.pth`` file (so the dependencies are not downloaded again; ``--system-site-packages``
would expose the base interpreter's packages, not those of the venv that CI and the
developers run in), and not the checkout: no PYTHONPATH, and the editable install's own
``.pth`` is not read from a folder added that way.  Costs one cold compile of the
exact-method kernels, in the installed copy's own cache.
"""

import os
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "src" / "vibroimpact" / "examples"


def _can_build_without_isolation() -> bool:
    """setuptools here can build a wheel itself (>= 70.1, or the wheel package is there)."""
    try:
        import setuptools
    except ImportError:
        return False
    try:
        import wheel  # noqa: F401
        return True
    except ImportError:
        major, minor = (int(p) for p in setuptools.__version__.split(".")[:2])
        return (major, minor) >= (70, 1)


def _check(cmd, **kw):
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, **kw)
    assert done.returncode == 0, f"{cmd}: {done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(wheel path, venv folder, environment for its commands)."""
    tmp = tmp_path_factory.mktemp("install")
    source = tmp / "source"               # a copy: the build writes build/ and egg-info
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        (source / name).write_bytes((ROOT / name).read_bytes())
    _check(["cp", "-r", str(ROOT / "src"), str(source / "src")])
    for cache in (source / "src").rglob("__pycache__"):
        _check(["rm", "-rf", str(cache)])
    # offline where this setuptools can build; else pip fetches setuptools, as `pip install` does
    isolation = ["--no-build-isolation"] if _can_build_without_isolation() else []
    _check([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", *isolation,
            "-w", str(tmp / "dist"), str(source)])
    wheel = next((tmp / "dist").glob("vibroimpact-*.whl"))
    venv = tmp / "venv"
    _check([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    python = venv / "bin" / "python"
    target = Path(_check([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]
                         ).stdout.strip())
    (target / "dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    env["NUMBA_CACHE_DIR"] = str(tmp / "numba-cache")
    _check([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
           env=env)
    return wheel, venv, env, tmp


def test_the_installed_package_runs_from_elsewhere(installed):
    wheel, venv, env, tmp = installed
    shipped = sorted(p.relative_to(EXAMPLES).as_posix() for p in EXAMPLES.rglob("*.toml"))
    assert "paper/free_impulse.toml" in shipped and "free_vibration.toml" in shipped
    inside = {n.split("vibroimpact/examples/", 1)[1] for n in zipfile.ZipFile(wheel).namelist()
              if n.startswith("vibroimpact/examples/") and n.endswith(".toml")}
    assert sorted(inside) == shipped

    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    where = _check([str(venv / "bin" / "python"), "-c", "import vibroimpact; print(vibroimpact.__file__)"],
                   cwd=elsewhere, env=env).stdout.strip()
    assert Path(where).is_relative_to(venv), where           # the wheel's copy, not the checkout
    command = str(venv / "bin" / "vibroimpact")

    listing = _check([command, "examples"], cwd=elsewhere, env=env).stdout.splitlines()
    assert [line.split()[0] for line in listing] == sorted(
        (n[:-5] for n in shipped), key=lambda n: (n.count("/"), n))
    assert all(len(line.split(None, 1)) == 2 for line in listing)    # each with its description

    # fig4 (collocation and impulse, one driver specialisation with simulate's below: the
    # installed copy's cold compile is paid once)
    _check([command, "reproduce", "--quick", "fig4", "-o", "figs"], cwd=elsewhere, env=env)
    assert (elsewhere / "figs" / "fig4.png").stat().st_size > 10_000
    assert {"free_impulse.nc", "free_cp1.nc", "free_cp2.nc", "free_cp3.nc"} <= {
        p.name for p in (elsewhere / "figs").glob("*.nc")}

    _check([command, "simulate", "free_vibration", "--t-end", "0.5", "-o", "x.nc"],
           cwd=elsewhere, env=env)
    import xarray as xr

    with xr.open_dataset(elsewhere / "x.nc") as ds:
        assert ds.attrs["status"] == "ok"
        assert float(ds.attrs["t_reached"]) == 0.5
        assert ds.sizes["impact"] >= 1     # w(x_i) swings from -1.01 past the stop within t = 0.35
    with xr.open_dataset(elsewhere / "figs" / "free_cp3.nc") as ds:
        assert ds.attrs["reproduce_source"] == "examples/paper/free_cp3.toml"
