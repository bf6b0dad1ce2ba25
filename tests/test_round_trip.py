"""What the app records and downloads, it loads back: a full recording, through the download server."""

from __future__ import annotations

import gzip
import http.client
import io
import threading

import numpy as np
import pytest

from octarm_app.app.downloads import CSV_NAME, Downloads
from octarm_app.app.file_server import PREFIX, FileServer
from octarm_app.core.limits import RECORDING_SAMPLES
from octarm_app.io import run_csv
from octarm_app.io.presets import load_preset
from octarm_app.io.run_csv import MAX_RUN_BYTES, MAX_RUN_ROWS, read_run
from octarm_app.io.trajectory_csv import COLUMNS, CONTROLLED_COLUMNS, format_rows, world_columns_of
from octarm_app.kernels.layout import MAX_LOADS, MAX_OBSTACLES
from octarm_app.live import engine as eng


def test_limits_cover_a_full_recording_of_the_widest_rows():
    assert eng.RECORDER_CAPACITY == RECORDING_SAMPLES
    assert MAX_RUN_ROWS > RECORDING_SAMPLES
    world = world_columns_of(MAX_LOADS, MAX_OBSTACLES, pull=True)  # every load and obstacle, and a pull
    widest = np.full((1, len(CONTROLLED_COLUMNS) + len(world)), -1.2345678901234567e-100)
    assert RECORDING_SAMPLES * len(format_rows(widest)) <= MAX_RUN_BYTES


def _csv(rows: int, columns=COLUMNS) -> bytes:
    rng = np.random.default_rng(3)
    table = rng.uniform(-2, 2, (rows, len(columns)))
    table[:, 0] = np.arange(rows) * 0.005
    table[:, 1:4] = rng.uniform(0.1, 0.5, (rows, 3))
    text = "".join(",".join(f"{x!r}" for x in row) + "\n" for row in table.tolist())
    return (",".join(columns) + "\n" + text).encode()


@pytest.mark.parametrize("columns", [COLUMNS, CONTROLLED_COLUMNS, COLUMNS[:7]])
def test_the_fast_reader_reads_what_the_row_by_row_reader_reads(columns, monkeypatch):
    data = _csv(1_000, columns)
    fast = read_run(data, "x.csv")
    monkeypatch.setattr(run_csv, "_fast_table", lambda *a: None)
    slow = read_run(data, "x.csv")
    for name in ("t", "q", "qd", "tau"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))


def test_a_fault_is_named_by_line_and_column_whichever_reader_sees_it_first():
    data = _csv(50)
    lines = data.split(b"\n")
    fields = lines[30].split(b",")
    fields[2] = b"nan"
    lines[30] = b",".join(fields)
    with pytest.raises(run_csv.RunFileError, match=r"x\.csv: line 31, column d2: 'nan' is not finite"):
        read_run(b"\n".join(lines), "x.csv")


@pytest.mark.slow
def test_a_full_recording_downloads_and_loads_back_as_the_same_run():
    """30 min at 200 Hz recorded (the default arm driven by a torque, unpaced), downloaded through
    the download server as the browser fetches it, and loaded back as the Runs folder loads a file:
    the run's last pose is the live arm's at the end of the recording, to the last bit."""
    engine = eng.SimEngine(load_preset("octarm_interactive"))
    engine._apply(eng.SetTauVector((0.0, 0.0, 2.0, 0.5, -0.3, 0.2)))
    while engine.snapshot().recorded < eng.RECORDER_CAPACITY:
        engine._apply(eng.Step(1.0))
    snap = engine.snapshot()
    assert snap.failure is None and snap.recorded == RECORDING_SAMPLES
    files = FileServer("127.0.0.1", 0).start()
    try:
        downloads = Downloads.__new__(Downloads)  # the button's logic without a viser server
        downloads._engine, downloads._files, downloads._busy = engine, files, threading.Lock()
        path = files.offer(CSV_NAME, "application/gzip", downloads._csv)
        assert path.startswith(PREFIX)
        conn = http.client.HTTPConnection("127.0.0.1", files.port, timeout=120)
        conn.request("GET", path)
        response = conn.getresponse()
        assert response.status == 200
        data = response.read()
        conn.close()
    finally:
        files.stop()
    assert len(gzip.decompress(data)) > 64 * 2**20  # beyond what the reader used to accept
    ghost = read_run(data, CSV_NAME, snap.params)
    live = engine.trajectory()
    assert len(ghost.t) == RECORDING_SAMPLES
    np.testing.assert_array_equal(ghost.t, live.t)
    np.testing.assert_array_equal(ghost.q[-1], live.q[-1])
    np.testing.assert_array_equal(ghost.q[-1], snap.q)  # the arm stopped on a recorded sample
    np.testing.assert_array_equal(ghost.qd, live.qd)
    assert io.BytesIO(data).read(2) == b"\x1f\x8b"
