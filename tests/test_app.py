"""The browser app without a browser: binding, start-up, readouts, signals (layering: test_architecture)."""

from __future__ import annotations

import subprocess
import sys
import time
import urllib.request

import pytest


def _listening_addresses(port: int) -> set[str]:
    """IPv4 addresses with a socket listening on ``port``, from /proc/net/tcp."""
    found = set()
    with open("/proc/net/tcp") as f:
        lines = f.read().splitlines()[1:]
    for line in lines:
        local, state = line.split()[1], line.split()[3]
        addr_hex, port_hex = local.split(":")
        if state == "0A" and int(port_hex, 16) == port:  # 0A = LISTEN
            b = bytes.fromhex(addr_hex)[::-1]
            found.add(".".join(str(x) for x in b))
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/net/tcp")
def test_server_binds_loopback_by_default(running_app):
    """With no host given, the server listens on 127.0.0.1 only and answers there."""
    port = int(running_app.rsplit(":", 1)[1])
    assert _listening_addresses(port) == {"127.0.0.1"}
    with urllib.request.urlopen(running_app, timeout=10) as response:
        assert response.status == 200


def test_non_loopback_host_warns(monkeypatch, capsys):
    """Binding anything but loopback prints the no-authentication warning (server construction mocked)."""
    from octarm_app.app import server as app_server

    created = {}

    class FakeServer:
        def __init__(self, host, port, verbose):
            created.update(host=host, port=port)
            raise SystemExit(0)

    monkeypatch.setattr(app_server.viser, "ViserServer", FakeServer)
    with pytest.raises(SystemExit):
        app_server.serve(host="0.0.0.0", port=8123)
    assert created == {"host": "0.0.0.0", "port": 8123}
    assert "no authentication" in capsys.readouterr().err
    assert app_server.is_loopback("127.0.0.1") and app_server.is_loopback("::1")
    assert app_server.is_loopback("localhost") and not app_server.is_loopback("0.0.0.0")


def test_readouts_show_state_and_checks():
    """The readout table names the quantities with units and shows the failure message when paused."""
    from octarm_app.app.readouts import format_readouts
    from octarm_app.io.presets import load_preset
    from octarm_app.live import engine as eng

    e = eng.SimEngine(load_preset("octarm_interactive"))
    snap = e.snapshot()
    text = format_readouts(snap)
    for needle in ("simulated time", "d1 d2 d3 [m]", "k1 k2 k3 [1/m]", "det M", "skew residual", "recording"):
        assert needle in text
    assert f"{snap.diagnostics.det_mass_matrix:.4e}" in text
    e._fail("section length d1 reached the minimum length")
    assert "minimum length" in format_readouts(e.snapshot())


def _start(args: list[str], until: str = "arm live"):
    """`octarm-app` in a real process, read up to the line containing ``until``.

    Returns (process, lines printed so far, URL or None).
    """
    proc = subprocess.Popen(
        [sys.executable, "-m", "octarm_app", "--port", "0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if until in line:
            break
    urls = [line.split("open ", 1)[1].split()[0] for line in lines if "open http://" in line]
    return proc, lines, (urls[0] if urls else None)


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_ctrl_c_and_sigterm_stop_cleanly(sig):
    """`octarm-app` in a real process: Ctrl-C (SIGINT) or SIGTERM stops it with exit code 0, no traceback."""
    import signal

    proc, output, url = _start([], until="open http://127.0.0.1:")
    try:
        assert url is not None, "".join(output)
        time.sleep(0.5)
        proc.send_signal(getattr(signal, sig))
        rest, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    text = "".join(output) + rest
    assert proc.returncode == 0, text
    assert "Traceback" not in text
    assert "octarm_app: stopped" in text


def _markdown(client, needle: str) -> str:
    with client.lock:
        texts = [
            str(e.props.get("_markdown", "")) for e in client.gui.values() if e.kind == "GuiMarkdownMessage"
        ]
    return next((t for t in texts if needle in t), "")


@pytest.mark.slow
@pytest.mark.parametrize("paused", [False, True])
def test_app_serves_at_once_and_starts_playing_unless_paused(paused):
    """The URL is printed before the kernels are ready; the arm then plays (or waits, with --paused),
    and the Run folder says which at a glance."""
    from viser_ws import ViserClient

    proc, lines, url = _start(["--paused"] if paused else [])
    try:
        text = "".join(lines)
        assert url is not None, text
        url_line = next(i for i, line in enumerate(lines) if "open http://" in line)
        live_line = next(i for i, line in enumerate(lines) if "arm live" in line)
        assert url_line < live_line, "the page must be served before the kernels are ready"
        assert ("arm live (paused" if paused else "arm live (playing") in lines[live_line]
        with ViserClient(url) as client:
            assert client.wait_for(
                lambda: "Paused" in _markdown(client, "Paused") or "Running" in _markdown(client, "Running"),
                timeout=10,
            )
            if paused:
                assert "Paused" in _markdown(client, "Paused")
            else:
                assert client.wait_for(lambda: "Running" in _markdown(client, "Running"), timeout=10)
                status = _markdown(client, "Running")
                assert "real time" in status
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
    assert proc.returncode == 0
