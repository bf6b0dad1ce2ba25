"""Runs read back (`io.run_csv`), recorded as viser scenes (`app.recording`), and `octarm-app render`.

Round trips against the run itself: the CSV read back equals the trajectory
that wrote it; a measured-style CSV (t and q only) gets its rates from
finite differences, checked against the integrator's q'; the recording's
frames, decoded from the .viser bytes with the format viser documents, hold
the backbone of q at their times; every class of bad file is refused naming
the line and column.
"""

from __future__ import annotations

import gzip
import math

import msgspec
import numpy as np
import pytest
import zstandard
from viser_ws import restore_arrays

from octarm_app import load_preset, simulate_preset
from octarm_app.app import recording
from octarm_app.cli import EXIT_OK, EXIT_USAGE, main
from octarm_app.core.model import backbone
from octarm_app.io import run_csv
from octarm_app.io.run_csv import RunFileError, read_run, sidecar_params
from octarm_app.io.trajectory_csv import csv_bytes, write_trajectory

BACKBONE = "/arm/backbone"


@pytest.fixture(scope="module")
def run():
    return simulate_preset(load_preset("vertical_gravity"), t_end=1.0)


def measured_csv(traj, every: int = 1) -> bytes:
    """What a real arm's log typically has: t and the configuration only."""
    lines = ["t,d1,d2,d3,k1,k2,k3"]
    for t, q in zip(traj.t[::every], traj.q[::every]):
        lines.append(",".join(f"{x:.17g}" for x in (t, *q)))
    return ("\n".join(lines) + "\n").encode()


def decode_recording(data: bytes) -> tuple[float, list[tuple[float, dict]]]:
    """(duration [s], [(time [s], message dict)]) of a .viser file, arrays restored."""
    inner_size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=inner_size)
    length = int.from_bytes(inner[:8], "little")
    payload = msgspec.msgpack.decode(inner[8 : 8 + length])
    buffers, offset = [], 8 + length
    for size in payload["binaryBufferLengths"]:
        offset += -offset % 8
        buffers.append(inner[offset : offset + size])
        offset += size

    return payload["durationSeconds"], [(t, restore_arrays(m, buffers)) for t, m in payload["messages"]]


def backbone_frames(data: bytes) -> tuple[float, list[tuple[float, np.ndarray]]]:
    """The backbone's points at each time the recording sets them."""
    duration, messages = decode_recording(data)
    frames = []
    for t, m in messages:
        points = None
        if m.get("name") == BACKBONE and m.get("type") == "CatmullRomSplineMessage":
            points = m["props"]["points"]
        elif m.get("name") == BACKBONE and "points" in m.get("updates", {}):
            points = m["updates"]["points"]
        if points is not None:
            frames.append((t, np.asarray(points, dtype=float).reshape(-1, 3)))
    return duration, frames


def test_csv_read_back_is_the_run(run):
    back = read_run(csv_bytes(run), "run.csv", run.params)
    for a in ("t", "q", "qd", "tau"):
        np.testing.assert_array_equal(getattr(back, a), getattr(run, a))  # 17 digits: exact
    np.testing.assert_array_equal(back.tip, run.tip)
    gz = read_run(gzip.compress(csv_bytes(run)), "run.csv.gz", run.params)
    np.testing.assert_array_equal(gz.q, run.q)


def test_measured_style_csv_gets_rates_from_the_model(run):
    back = read_run(measured_csv(run), "measured.csv", run.params)
    np.testing.assert_array_equal(back.q, run.q)
    assert back.info["rates"] == "finite differences of q"
    # Second-order differences at 1 ms: error ~ dt^2 q''' / 6, far below the rates themselves.
    # (away from the first samples, where the arm is released from rest and q''' is large)
    scale = np.abs(run.qd).max(axis=0) + 1e-12
    assert np.max(np.abs(back.qd - run.qd)[20:-1] / scale) < 1e-3
    assert np.max(np.abs(back.qd - run.qd) / scale) < 5e-2
    assert np.all(back.tau == 0.0)


def test_sidecar_parameters_are_used(run, tmp_path):
    path = write_trajectory(run, tmp_path / "run.csv")
    assert sidecar_params(path) == run.params
    assert sidecar_params(tmp_path / "other.csv") is None
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "bad.csv").write_bytes(csv_bytes(run))
    with pytest.raises(RunFileError, match=r"bad\.json"):
        sidecar_params(tmp_path / "bad.csv")


GOOD = "t,d1,d2,d3,k1,k2,k3\n0,0.3,0.3,0.3,0,0,0\n0.001,0.3,0.3,0.3,0,0,0\n"


@pytest.mark.parametrize(
    "text, expected",
    [
        (GOOD.replace("0.001,0.3", "0.001,abc"), r"line 3, column d1: 'abc' is not a number"),
        (GOOD.replace("k3", "k4"), r"line 1: missing column\(s\) k3"),
        (GOOD.replace("0.001,", "0,"), r"line 3, column t: 0.0 s does not increase"),
        (
            GOOD.replace("0.001,0.3,0.3,0.3", "0.001,0.3,0.005,0.3"),
            r"line 3, column d2: 0.005 m is not above",
        ),
        (GOOD.replace("0.001,0.3,0.3,0.3,0,0,0", "0.001,0.3,0.3,0.3,0,nan,0"), r"line 3, column k2: 'nan'"),
        (
            GOOD.replace("0.001,0.3,0.3,0.3,0,0,0", "0.001,0.3,0.3,0.3,0,0,inf"),
            r"column k3: 'inf' is not finite",
        ),
        (GOOD.replace("0.001,0.3,0.3,0.3,0,0,0", "0.001,0.3,0.3"), r"line 3: 3 fields, the header has 7"),
        ("", "empty file"),
        ("t,d1,d2,d3,k1,k2,k3\n0,0.3,0.3,0.3,0,0,0\n", "1 data row"),
    ],
)
def test_bad_files_name_line_and_column(text, expected):
    with pytest.raises(RunFileError, match=expected) as info:
        read_run(text.encode(), "bad.csv")
    assert str(info.value).startswith("bad.csv")


def test_undecodable_files_and_the_limits(monkeypatch):
    with pytest.raises(RunFileError, match="not UTF-8"):
        read_run(b"t,d1\n\xff\xfe\x00", "bin.csv")
    with pytest.raises(RunFileError, match="gzip"):
        read_run(b"\x1f\x8b" + b"\x00" * 20, "broken.csv.gz")
    monkeypatch.setattr(run_csv, "MAX_RUN_BYTES", 100)
    with pytest.raises(RunFileError, match="larger than"):
        read_run(GOOD.encode() * 3, "big.csv")
    with pytest.raises(RunFileError, match="larger than"):  # a gzip bomb is cut at the limit
        read_run(gzip.compress(b"0" * 10_000), "bomb.csv.gz")
    monkeypatch.setattr(run_csv, "MAX_RUN_BYTES", 2**20)
    monkeypatch.setattr(run_csv, "MAX_RUN_ROWS", 5)
    rows = "".join(f"{i * 1e-3},0.3,0.3,0.3,0,0,0\n" for i in range(6))
    with pytest.raises(RunFileError, match="more than 5 data rows"):
        read_run(("t,d1,d2,d3,k1,k2,k3\n" + rows).encode(), "long.csv")


def test_recording_plays_the_backbone_of_the_run_at_its_times(run):
    data = recording.record_run(run, fps=50).serialize()
    duration, frames = backbone_frames(data)
    assert duration == pytest.approx(run.t[-1] - run.t[0], abs=1e-12)
    assert len(frames) >= 50
    times = np.array([t for t, _ in frames])
    assert np.all(np.diff(times) >= 0)
    for t, points in frames[:: max(1, len(frames) // 8)] + frames[-1:]:
        i = int(np.argmin(np.abs(run.t - (run.t[0] + t))))
        assert abs(run.t[i] - run.t[0] - t) < 1e-9, "each frame is a sample of the run, at its time"
        np.testing.assert_allclose(points, backbone(run.q[i], points.shape[0]), rtol=0, atol=1e-6)


def test_render_command_writes_a_recording_or_a_page(run, tmp_path, capsys):
    csv = write_trajectory(run, tmp_path / "run.csv")
    assert main(["render", str(csv), "-o", str(tmp_path / "run.viser"), "--fps", "20"]) == EXIT_OK
    _, frames = backbone_frames((tmp_path / "run.viser").read_bytes())
    np.testing.assert_allclose(frames[-1][1], backbone(run.q[-1], frames[-1][1].shape[0]), atol=1e-6)
    assert main(["render", str(csv), "-o", str(tmp_path / "run.html")]) == EXIT_OK
    assert (tmp_path / "run.html").read_text().lstrip().lower().startswith("<!doctype html")
    (tmp_path / "bad.csv").write_text(GOOD.replace("0.001,0.3", "0.001,x"))
    assert main(["render", str(tmp_path / "bad.csv"), "-o", str(tmp_path / "bad.viser")]) == EXIT_USAGE
    assert "line 3, column d1" in capsys.readouterr().err
    assert not (tmp_path / "bad.viser").exists()
    assert main(["render", str(csv), "-o", str(tmp_path / "run.mp4")]) == EXIT_USAGE


def test_show_displays_the_recording(run, tmp_path, monkeypatch):
    import octarm_app

    shown = []
    monkeypatch.setattr(
        recording.StateSerializer, "show", lambda self, height=400, dark_mode=False: shown.append(height)
    )
    serializer = octarm_app.show(write_trajectory(run, tmp_path / "run.csv"), fps=10, height=320)
    assert shown == [320]
    _, frames = backbone_frames(serializer.serialize())
    assert len(frames) >= 10


def test_frame_indices_keep_the_first_and_last_sample():
    t = np.arange(1001) * 1e-3
    picks = recording.frame_indices(t, 30.0)
    assert picks[0] == 0 and picks[-1] == 1000 and np.all(np.diff(picks) > 0)
    assert 30 <= len(picks) <= 32
    with pytest.raises(ValueError, match="fps"):
        recording.frame_indices(t, math.nan)
