"""What the command line says to a newcomer: plain help, hints for names from MATLAB/scipy,
no Python ``None`` in messages, the energy budget split, and exit status 1 for a failed run."""

from __future__ import annotations

import pytest

from vibroimpact import __version__
from vibroimpact.cli import EXIT_RUN_FAILED, EXIT_USAGE, main

FREE = "[initial]\nmodal_velocity = [30.0]\n[beam]\nmodes = 1\n[solver]\nt_end = 1.0\n"
DAMPED = ("[beam]\nmodes = 2\ndamping = 0.05\n[initial]\nmodal_displacement = [0.1, 0.0]\n"
          "[solver]\nt_end = 3.0\n")


def _cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _scene(tmp_path, body, name="scene.toml"):
    path = tmp_path / name
    path.write_text(body)
    return path


def test_help_is_plain_words_and_lists_the_allowed_values(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    assert "``" not in text and "seed paper" not in text
    for command in ("simulate", "sweep", "plot", "reproduce", "convergence"):
        assert command in text
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = capsys.readouterr().out
    for method in ("exact", "rk4", "dopri5", "scan"):
        assert method in text
    assert "1e-6" in text and "1e-9" in text          # the defaults of rtol and atol


@pytest.mark.parametrize("flag", ["-V", "--version"])
def test_version_flags(capsys, flag):
    assert _cli(capsys, flag) == (0, f"{__version__}\n", "")


def test_simulate_without_output_prints_the_table_and_writes_nothing(capsys, tmp_path, monkeypatch):
    scene = _scene(tmp_path, FREE)
    monkeypatch.chdir(tmp_path)
    code, out, err = _cli(capsys, "simulate", scene)
    assert code == 0 and err == ""
    assert "v before" in out and "status ok" in out and "wrote" not in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]


@pytest.mark.parametrize("name", ["rk45", "RK45", "ode45"])
def test_matlab_and_scipy_method_names_point_to_dopri5(capsys, tmp_path, name):
    code, out, err = _cli(capsys, "simulate", _scene(tmp_path, FREE), "--method", name)
    assert code == EXIT_USAGE and out == ""
    assert f"solver.method = '{name}'" in err
    assert "Dormand-Prince" in err and "'dopri5'" in err and "did you mean 'rk4'" not in err
    assert err.count("\n") == 1


def test_a_sweep_file_given_to_simulate_says_to_use_sweep(capsys, tmp_path):
    sweep = _scene(tmp_path, FREE + '[sweep]\nparameter = "obstacle.restitution"\n'
                   "start = 0.5\nstop = 1.0\nnum = 3\n", "sweep.toml")
    code, _, err = _cli(capsys, "simulate", sweep)
    assert code == EXIT_USAGE and "vibroimpact sweep" in err and err.count("\n") == 1


def test_messages_never_show_python_none(capsys, tmp_path):
    code, _, err = _cli(capsys, "simulate", _scene(tmp_path, FREE), "--method", "rk4")
    assert code == EXIT_USAGE and "None" not in err
    assert "solver.dt is not set" in err and "rk4" in err


def test_a_negative_sweep_start_names_the_value_that_fails(capsys, tmp_path):
    sweep = _scene(tmp_path, '[forcing]\namplitude = 1.0\nomega = 5.0\n[sweep]\n'
                   'parameter = "forcing.omega"\nstart = -1.0\nstop = 5.0\nnum = 4\n')
    code, _, err = _cli(capsys, "sweep", sweep, "-o", tmp_path / "x.nc")
    assert code == EXIT_USAGE and "(value 0)" not in err
    assert "value number 1 of 4" in err and "forcing.omega = -1.0" in err
    assert not (tmp_path / "x.nc").exists()


def test_the_energy_summary_separates_impacts_from_damping(capsys, tmp_path):
    code, out, _ = _cli(capsys, "simulate", _scene(tmp_path, DAMPED), "-o", tmp_path / "d.nc")
    assert code == 0
    from vibroimpact import open_results

    a = open_results(tmp_path / "d.nc").attrs
    assert a["impacts_total"] == 0 and a["energy_lost_damping"] > 0
    assert "no impacts" in out
    assert "lost at impacts 0," in out
    assert f"to damping {a['energy_lost_damping']:.6g}" in out


@pytest.mark.filterwarnings("ignore::RuntimeWarning")      # numpy on the overflowing state
def test_a_run_that_ends_badly_exits_with_status_1_and_says_why(capsys, tmp_path):
    scene = _scene(tmp_path, "[forcing]\namplitude = 1e308\nomega = 5.0\n[solver]\nt_end = 1.0\n")
    code, out, err = _cli(capsys, "simulate", scene, "-o", tmp_path / "f.nc", "--quiet")
    assert code == EXIT_RUN_FAILED and out == ""
    assert "status nonfinite" in err and "non-finite" in err
    assert (tmp_path / "f.nc").exists()                   # the record of the failed run is kept


def test_a_reader_that_stops_early_is_not_an_error(monkeypatch, capsys):
    """``vibroimpact examples | head -1``: a closed pipe ends the command quietly, exit 0."""
    import os

    read_end, write_end = os.pipe()
    os.close(read_end)                              # the reader has gone
    with capsys.disabled(), open(write_end, "w", buffering=1) as closed_pipe:
        monkeypatch.setattr("sys.stdout", closed_pipe)
        code = main(["examples"])
        monkeypatch.undo()
    assert code == 0
