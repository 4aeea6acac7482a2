"""The `vibroimpact simulate` command on good and bad files, and the modal basis."""

import math
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from vibroimpact import modal
from vibroimpact.cli import main

SWEEPS = __import__("pathlib").Path(__file__).resolve().parents[1] / "src" / "vibroimpact" / "examples"


def test_simulate_writes_dataset_and_prints_table(tmp_path, capsys):
    out = tmp_path / "free.nc"
    assert main(["simulate", str(SWEEPS / "free_vibration.toml"), "-o", str(out), "--t-end", "2"]) == 0
    text = capsys.readouterr().out
    assert "status ok" in text and "0.304040228775" in text
    ds = xr.open_dataset(out)
    assert ds.attrs["solver_t_end"] == 2.0 and ds.sizes["impact"] == 3
    ds.close()


@pytest.mark.parametrize("content, field", [
    ("[beam]\nmodes = 0\n", "beam.modes"),
    ("[beam]\nmode = 4\n", "did you mean 'modes'"),
    ("[obstacle]\nlaw = 'impluse'\n", "did you mean 'impulse'"),
    ("[obstacle]\nrestitution = 1.5\n", "obstacle.restitution"),
    ("[forcing]\nomega = nan\n", "forcing.omega"),
    ("[initial]\ndisplacement = [1.5]\n", "penetrates the stop"),
    ("[beam\nmodes = 4\n", "TOML"),
    ("[solver]\nmethod = 'ode45'\n", "solver.method"),
])
def test_bad_scene_file_one_line_error_no_output(tmp_path, content, field):
    scene = tmp_path / "bad.toml"
    scene.write_text(content)
    out = tmp_path / "out.nc"
    proc = subprocess.run([sys.executable, "-m", "vibroimpact.cli", "simulate", str(scene), "-o", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], proc.stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [scene]          # no temp file left behind either


def test_bad_options(tmp_path, capsys):
    scene = str(SWEEPS / "free_vibration.toml")
    assert main(["simulate", scene, "-o", str(tmp_path / "x.nc"), "--t-end", "-3"]) == 2
    assert "solver.t_end" in capsys.readouterr().err
    assert main(["simulate", scene, "-o", str(tmp_path / "missing" / "x.nc")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["simulate", str(tmp_path / "nope.toml"), "-o", str(tmp_path / "x.nc")]) == 2
    assert "not found" in capsys.readouterr().err
    assert not (tmp_path / "x.nc").exists()


def test_frequencies_and_shapes():
    np.testing.assert_allclose(modal.frequencies(3), [math.pi**2, 4 * math.pi**2, 9 * math.pi**2])
    phi = modal.mode_shapes(0.5, 4)
    assert phi[1] == 0.0 and phi[3] == 0.0                # exact nodes, not 1e-16
    np.testing.assert_allclose(phi[[0, 2]], [math.sqrt(2), -math.sqrt(2)], rtol=1e-15)
    # mass normalisation: int_0^1 phi_j phi_k dx = delta_jk
    x, w = np.polynomial.legendre.leggauss(64)
    gram = (0.5 * w * modal.mode_shapes(0.5 * (x + 1), 6).T) @ modal.mode_shapes(0.5 * (x + 1), 6)
    np.testing.assert_allclose(gram, np.eye(6), atol=1e-14)


def test_projection_matches_sine_series_and_closed_form():
    coeffs = [-1.01, 0.2, 0.0, 0.05]
    shape = lambda x: sum(a * np.sin((k + 1) * np.pi * x) for k, a in enumerate(coeffs))
    np.testing.assert_allclose(modal.project(shape, 6), modal.sine_series_to_modal(coeffs, 6), atol=1e-14)
    # a parabola x(1-x): eta_j = sqrt2 * 4 / (j pi)^3 for odd j, 0 for even j
    eta = modal.project(lambda x: x * (1 - x), 7)
    j = np.arange(1, 8)
    exact = np.where(j % 2 == 1, math.sqrt(2) * 4 / (j * math.pi) ** 3, 0.0)
    np.testing.assert_allclose(eta, exact, atol=1e-15)


def test_collocation_matrix_is_phi_inverse_d_phi():
    points = [0.2, 0.3, 0.7]
    c = modal.collocation_matrix(points, 0.5, 4, 0.8)
    phi = modal.mode_shapes(np.array(points + [0.5]), 4)
    v = np.array([0.3, -1.0, 2.0, 0.5])
    after = c @ v
    np.testing.assert_allclose(phi[:3] @ after, phi[:3] @ v, atol=1e-13)     # unchanged at points
    assert phi[3] @ after == pytest.approx(-0.8 * (phi[3] @ v), rel=1e-13)  # -R at x_i
