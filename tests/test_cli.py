"""The octarm-app command line: help, presets, simulate (CSV), check, serve (with a fake app)."""

from __future__ import annotations

import hashlib
import inspect
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest

from octarm_app import cli
from octarm_app.io.presets import DEFAULT_PRESET, load_preset, preset_dir, preset_names
from octarm_app.io.trajectory_csv import COLUMNS, read_trajectory_csv, trajectory_table
from octarm_app.kernels import layout
from octarm_app.sim.simulate import simulate_preset
from octarm_app.sweeps import sweep_names

SUBCOMMANDS = ("serve", "presets", "simulate", "check", "verify", "sweep")


def command() -> list[str]:
    """The installed console script next to this interpreter, else `python -m octarm_app`."""
    script = Path(sys.executable).parent / "octarm-app"
    if script.exists():
        return [str(script)]
    found = shutil.which("octarm-app")
    if found and Path(found).resolve().parent == Path(sys.executable).resolve().parent:
        return [found]
    return [sys.executable, "-m", "octarm_app"]


def run_cli(*args: str, timeout: float = 120, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*command(), *args], capture_output=True, text=True, timeout=timeout, **kw)


# --------------------------------------------------------------------------- help


@pytest.mark.parametrize("sub", ("",) + SUBCOMMANDS)
def test_help_runs_from_the_console_script(sub):
    args = [sub, "--help"] if sub else ["--help"]
    result = run_cli(*args)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: octarm-app")
    assert "Traceback" not in result.stderr
    if not sub:
        for name in SUBCOMMANDS:
            assert name in result.stdout


def test_python_dash_m_runs():
    result = subprocess.run(
        [sys.executable, "-m", "octarm_app", "--help"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0 and "usage: octarm-app" in result.stdout


def test_version(capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("octarm-app ")


# --------------------------------------------------------------------------- presets


def test_presets_lists_each_with_its_description(capsys):
    assert cli.main(["presets"]) == 0
    presets, sweeps = capsys.readouterr().out.split("\n\n")
    lines = presets.splitlines()
    assert len(lines) == len(preset_names())
    assert sweeps.splitlines()[0].startswith("Sweeps")
    assert [line.split()[0] for line in sweeps.splitlines()[1:]] == sweep_names()
    for line, name in zip(lines, preset_names()):
        assert line.split()[0] == name
        assert load_preset(name).description in line


# --------------------------------------------------------------------------- serve


class ServeCalls(list):
    """(host, port, preset) of each serve() call; ``paused`` and ``download_port`` hold those keywords."""

    def __init__(self):
        super().__init__()
        self.paused: list[bool] = []
        self.download_port: list[int | None] = []


@pytest.fixture
def fake_app(monkeypatch):
    calls = ServeCalls()
    module = types.ModuleType("octarm_app.app")

    def serve(
        host: str = "127.0.0.1",
        port: int = 8080,
        preset: str = DEFAULT_PRESET,
        *,
        paused,
        download_port,
        controller=None,
    ) -> None:
        calls.append((host, port, preset))
        calls.paused.append(paused)
        calls.download_port.append(download_port)

    module.serve = serve
    monkeypatch.setitem(sys.modules, "octarm_app.app", module)
    return calls


@pytest.mark.parametrize(
    "argv, expected",
    [
        ([], ("127.0.0.1", 8080, DEFAULT_PRESET)),
        (["serve"], ("127.0.0.1", 8080, DEFAULT_PRESET)),
        (["--host", "0.0.0.0", "--port", "8080"], ("0.0.0.0", 8080, DEFAULT_PRESET)),
        (["--port", "9001", "--preset", "vertical_gravity"], ("127.0.0.1", 9001, "vertical_gravity")),
        (
            ["serve", "--host", "::1", "--port", "0", "--preset", "straight_start"],
            ("::1", 0, "straight_start"),
        ),
        (["--port", "7000", "serve"], ("127.0.0.1", 7000, DEFAULT_PRESET)),
    ],
)
def test_serve_arguments(fake_app, argv, expected):
    assert cli.main(argv) == 0
    assert fake_app == [expected]


@pytest.mark.parametrize(
    "argv, paused",
    [
        ([], False),
        (["serve"], False),
        (["--paused"], True),
        (["serve", "--paused"], True),
        (["--paused", "serve", "--port", "9001"], True),
        (["serve", "--preset", "straight_start", "--paused"], True),
    ],
)
def test_serve_paused_flag(fake_app, argv, paused):
    assert cli.main(argv) == 0
    assert fake_app.paused == [paused]
    assert len(fake_app) == 1


@pytest.mark.parametrize(
    "argv, download_port",
    [([], None), (["--download-port", "8081"], 8081), (["serve", "--download-port", "0"], 0)],
)
def test_serve_download_port(fake_app, argv, download_port):
    assert cli.main(argv) == 0
    assert fake_app.download_port == [download_port]


def test_serve_refuses_a_bad_download_port(fake_app, capsys):
    assert cli.main(["--download-port", "70000"]) == 2
    assert "port must be in 0..65535, got 70000" in capsys.readouterr().err
    assert fake_app == []


def test_serve_help_describes_paused():
    help_text = cli.build_parser().format_help()
    assert "--paused" in help_text and "start with the simulation paused" in help_text


def test_the_app_serve_accepts_paused():
    app = pytest.importorskip("octarm_app.app")
    params = inspect.signature(app.serve).parameters
    assert "paused" in params and params["paused"].default is False


def test_serve_accepts_a_preset_path(fake_app):
    path = str(preset_dir() / "paper_step_extension.toml")
    assert cli.main(["--preset", path]) == 0
    assert fake_app == [("127.0.0.1", 8080, path)]


@pytest.mark.parametrize(
    "argv", [["--preset", "no_such_preset"], ["serve", "--port", "70000"], ["--port", "x"]]
)
def test_serve_bad_input_exits_2_without_serving(fake_app, argv, capsys):
    assert cli.main(argv) == 2
    assert fake_app == []
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err


def test_serve_refuses_a_preset_the_app_cannot_show(fake_app, tmp_path, capsys):
    """A valid preset whose mass is beyond the app's mass slider is a usage error naming file and key."""
    text = (preset_dir() / "octarm_interactive.toml").read_text().replace("mass = 1.5 ", "mass = 20.0 ")
    path = tmp_path / "heavy.toml"
    path.write_text(text)
    assert cli.main(["--preset", str(path)]) == 2
    assert fake_app == []
    err = capsys.readouterr().err
    assert "heavy.toml" in err and "params.mass" in err and "[0.05, 10] kg" in err
    assert "Traceback" not in err


# --------------------------------------------------------------------------- simulate


def test_csv_round_trips_to_the_last_bit(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert cli.main(["simulate", "paper_bend_extend", "-o", str(out), "--t-end", "2", "--no-progress"]) == 0
    assert "wrote" in capsys.readouterr().out
    expected = trajectory_table(
        simulate_preset(load_preset("paper_bend_extend"), t_end=2.0, progress=lambda *a: None)
    )
    header = out.read_text().splitlines()[0]
    assert header.split(",") == list(COLUMNS)
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == expected.shape == (2001, len(COLUMNS))
    assert np.array_equal(data, expected)  # bit for bit
    by_name = read_trajectory_csv(out)
    assert np.array_equal(by_name["d3"], expected[:, COLUMNS.index("d3")])
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["samples"] == 2001
    assert meta["integrator"]["method"] == "rk4"
    assert "tau3" in meta["schedule"]


def test_simulate_overrides_method_and_dt(tmp_path):
    out = tmp_path / "adaptive.csv"
    argv = [
        "simulate",
        "straight_start",
        "-o",
        str(out),
        "--t-end",
        "1",
        "--dt",
        "0.01",
        "--method",
        "adaptive",
    ]
    assert cli.main([*argv, "--no-metadata"]) == 0
    expected = simulate_preset(
        load_preset("straight_start"), t_end=1.0, dt=0.01, method="adaptive", progress=lambda *a: None
    )
    assert np.array_equal(np.loadtxt(out, delimiter=",", skiprows=1), trajectory_table(expected))
    assert not out.with_suffix(".json").exists()


def test_simulate_runs_a_controller_preset_with_method_implicit(tmp_path):
    from octarm_app.io.trajectory_csv import CONTROLLED_COLUMNS

    out = tmp_path / "implicit.csv"
    argv = ["simulate", "control_tip_setpoint", "-o", str(out), "--t-end", "0.5", "--method", "implicit"]
    assert cli.main([*argv, "--no-progress"]) == 0
    expected = simulate_preset(
        load_preset("control_tip_setpoint"), t_end=0.5, method="implicit", progress=lambda *a: None
    )
    data = read_trajectory_csv(out)
    assert tuple(data) == CONTROLLED_COLUMNS
    np.testing.assert_array_equal(data["d1"], expected.q[:, 0])
    np.testing.assert_array_equal(data["ref_d1"], expected.control[:, layout.K_REF.start])
    integrator = json.loads(out.with_suffix(".json").read_text())["integrator"]
    assert integrator["method"] == "implicit" and integrator["input_hold"] == "zero-order"
    for key in ("steps", "rejected_steps", "rhs_evaluations", "jacobians"):
        assert integrator[key] == expected.info[key]
    assert integrator["jacobians"] > 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "no_such_preset", "-o", "{tmp}/x.csv"], "unknown preset"),
        (["simulate", "paper_step_extension", "-o", "{tmp}/x.csv", "--dt", "0.3"], "multiple of dt"),
        (["simulate", "paper_step_extension", "-o", "{tmp}/nowhere/x.csv"], "does not exist"),
        (["simulate", "paper_step_extension", "-o", "{tmp}/x.txt"], ".csv"),
        (["simulate", "paper_step_extension", "-o", "{tmp}/x.csv", "--method", "euler"], "invalid choice"),
        (["simulate", "paper_step_extension", "-o", "{tmp}/x.csv", "--t-end", "nan"], "finite"),
        (
            ["simulate", "paper_step_extension", "-o", "{tmp}/x.csv", "--t-end", "10000"],
            "t_end = 10000.0 s with dt = 0.001 s gives 10,000,001 samples, more than MAX_SAMPLES = 5,000,000",
        ),
        (["check", "paper_step_extension", "--dt", "1e-300"], "more than MAX_SAMPLES = 5,000,000"),
    ],
)
def test_simulate_bad_input_exits_2(tmp_path, capsys, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert cli.main(argv) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_bad_preset_file_one_line_error_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        (preset_dir() / "paper_step_extension.toml").read_text().replace('kind = "step"', 'kind = "x"')
    )
    result = run_cli("check", str(bad))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert str(bad) in lines[0] and "inputs.tau3[0].kind" in lines[0] and "smooth_pulse" in lines[0]


def _failing_preset(tmp_path) -> Path:
    """A run that pulls section 3 to its minimum length within the run."""
    path = tmp_path / "pull.toml"
    text = (preset_dir() / "paper_step_extension.toml").read_text()
    path.write_text(
        text.replace("value = 1e-4, start = 0.0, end = 5.0", "value = -0.05, start = 0.0, end = 5.0")
    )
    return path


def test_simulation_error_writes_nothing_unless_asked(tmp_path, capsys):
    preset = _failing_preset(tmp_path)
    out = tmp_path / "out.csv"
    assert cli.main(["simulate", str(preset), "-o", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "simulation stopped" in err and "minimum length" in err and "no CSV written" in err
    assert not out.exists() and not out.with_suffix(".json").exists()

    assert cli.main(["simulate", str(preset), "-o", str(out), "--no-progress", "--keep-partial"]) == 1
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert 1 < data.shape[0] < 10001
    assert np.all(data[:, COLUMNS.index("d3")] > 0.01)
    assert "minimum length" in json.loads(out.with_suffix(".json").read_text())["integrator"]["status"]


def test_interrupt_in_process_leaves_the_old_file_untouched(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out.csv"
    out.write_text("old\n")

    def interrupt(self, t_done, t_end):
        if t_done > 1.0:
            raise KeyboardInterrupt

    monkeypatch.setattr(cli.preset_run.Progress, "__call__", interrupt)
    assert cli.main(["simulate", "paper_step_extension", "-o", str(out)]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "octarm-app: interrupted; no CSV written"
    assert out.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_sigint_mid_run_leaves_no_partial_file(tmp_path):
    """Run the CLI in a subprocess, wait for its progress bar, press Ctrl-C."""
    out = tmp_path / "long.csv"
    argv = ["simulate", "straight_start", "-o", str(out), "--t-end", "3000"]
    code, err = _signal_mid_run(argv, signal.SIGINT)
    assert code == 130, err
    assert "interrupted; no CSV written" in err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # no CSV, no sidecar, no temporary file


# --------------------------------------------------------------------------- check


@pytest.mark.parametrize("name", ["paper_step_extension", "octarm_interactive"])
def test_check_prints_the_model_checks(name, capsys):
    assert cli.main(["check", name, "--no-progress"]) == 0
    out = capsys.readouterr().out
    for label in ("min det M", "M' - 2V", "energy balance error", "min section length"):
        line = next(line for line in out.splitlines() if label in line)
        assert line.rstrip().endswith("PASS"), line
    assert out.rstrip().endswith("all checks passed")


def test_check_fails_on_a_tight_tolerance_and_on_an_early_stop(tmp_path, capsys):
    assert cli.main(["check", "paper_step_extension", "--energy-tol", "1e-12", "--t-end", "1"]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and out.rstrip().endswith("some checks FAILED")
    assert cli.main(["check", str(_failing_preset(tmp_path))]) == 1
    out = capsys.readouterr().out
    assert "simulation stopped early" in out and "minimum length" in out


def test_check_unknown_preset_exits_2(capsys):
    assert cli.main(["check", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown preset 'nope'" in err


def test_unwritable_output_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    def refuse(traj, path, metadata=True):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(cli.simulate, "write_trajectory", refuse)
    out = tmp_path / "x.csv"
    assert cli.main(["simulate", "paper_step_extension", "-o", str(out), "--t-end", "0.1"]) == 1
    err = capsys.readouterr().err
    assert err.strip() == f"octarm-app: error: {out}: cannot write: Permission denied"


# --------------------------------------------------------------------------- SIGTERM


def _signal_mid_run(argv, sig) -> tuple[int, str]:
    """Run the CLI in a subprocess on a long run, wait for its progress bar, send sig."""
    proc = subprocess.Popen([*command(), *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen = b""
    deadline = time.monotonic() + 90
    try:
        while b"simulated" not in seen:  # the tqdm bar: the run is under way
            assert proc.poll() is None, seen.decode(errors="replace")
            assert time.monotonic() < deadline, "no progress bar"
            ready, _, _ = select.select([proc.stderr], [], [], 1.0)
            if ready:
                seen += os.read(proc.stderr.fileno(), 4096)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, (seen + err).decode(errors="replace")


def test_sigterm_mid_run_is_handled_like_ctrl_c(tmp_path):
    out = tmp_path / "long.csv"
    argv = ["simulate", "straight_start", "-o", str(out), "--t-end", "3000"]
    code, err = _signal_mid_run(argv, signal.SIGTERM)
    assert code == 143, err
    assert "terminated; no CSV written" in err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # no CSV, no sidecar, no temporary file


def test_sigterm_mid_check(tmp_path):
    code, err = _signal_mid_run(["check", "straight_start", "--t-end", "3000"], signal.SIGTERM)
    assert code == 143, err
    assert err.rstrip().endswith("octarm-app: terminated")
    assert "Traceback" not in err


def test_sigterm_in_process_leaves_the_old_file_and_restores_the_handler(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out.csv"
    out.write_text("old\n")
    before = signal.getsignal(signal.SIGTERM)

    def terminate(self, t_done, t_end):
        if t_done > 1.0:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler raises at the next bytecode; never reached in full

    monkeypatch.setattr(cli.preset_run.Progress, "__call__", terminate)
    assert cli.main(["simulate", "paper_step_extension", "-o", str(out)]) == 143
    assert capsys.readouterr().err.strip() == "octarm-app: terminated; no CSV written"
    assert out.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_while_writing_is_held_until_the_files_are_complete(tmp_path, monkeypatch, capsys, sig, code):
    write = cli.simulate.write_trajectory

    def signalled_write(traj, path, metadata=True):
        os.kill(os.getpid(), sig)
        time.sleep(0.1)  # a handler that raised would have done so by now
        return write(traj, path, metadata=metadata)

    monkeypatch.setattr(cli.simulate, "write_trajectory", signalled_write)
    out = tmp_path / "out.csv"
    assert (
        cli.main(["simulate", "paper_step_extension", "-o", str(out), "--t-end", "0.5", "--no-progress"])
        == code
    )
    err = capsys.readouterr().err
    assert "after the run; the files were written completely" in err
    monkeypatch.undo()
    assert cli.main(["verify", str(out)]) == 0
    assert len(np.loadtxt(out, delimiter=",", skiprows=1)) == 501


# --------------------------------------------------------------------------- verify, --no-metadata


def test_verify_a_simulated_pair_then_a_changed_csv(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert (
        cli.main(["simulate", "paper_step_extension", "-o", str(out), "--t-end", "0.5", "--no-progress"]) == 0
    )
    capsys.readouterr()
    assert cli.main(["verify", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith(f"ok: {out} matches {tmp_path / 'run.json'}")
    assert "501 data rows" in printed and hashlib.sha256(out.read_bytes()).hexdigest() in printed

    lines = out.read_bytes().splitlines(keepends=True)
    out.write_bytes(b"".join(lines + lines[-1:]))  # one row too many
    result = run_cli("verify", str(out))
    assert result.returncode == 1, result
    assert "502 data rows, the sidecar records 501" in result.stdout
    assert "SHA-256" in result.stdout
    assert not result.stdout.startswith("ok") and "Traceback" not in result.stderr


def test_verify_missing_files(tmp_path, capsys):
    assert cli.main(["verify", str(tmp_path / "none.csv")]) == 1
    printed = capsys.readouterr().out
    assert "no such file" in printed and "no sidecar" in printed


def test_no_metadata_run_removes_an_older_sidecar(tmp_path, capsys):
    out = tmp_path / "run.csv"
    base = ["simulate", "paper_step_extension", "-o", str(out), "--no-progress"]
    assert cli.main([*base, "--t-end", "0.2"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.json"]
    assert cli.main([*base, "--t-end", "0.3", "--no-metadata"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]
    assert len(np.loadtxt(out, delimiter=",", skiprows=1)) == 301
    capsys.readouterr()
    assert cli.main(["verify", str(out)]) == 1
    assert "no sidecar" in capsys.readouterr().out
