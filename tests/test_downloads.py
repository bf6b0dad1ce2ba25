"""Downloads: the streamed files equal the files the writers make, and the HTTP server serves each once."""

from __future__ import annotations

import gzip
import http.client
import io
import json
import threading
import time
import zipfile

import numpy as np
import pytest

from octarm_app.app import file_server
from octarm_app.app.downloads import CSV_NAME, Downloads
from octarm_app.app.file_server import FileServer, fetch_script
from octarm_app.core.world import Disc
from octarm_app.io.downloads import StreamResult, csv_gz_stream, formatted_pieces, run_zip_stream
from octarm_app.io.presets import load_preset
from octarm_app.io.trajectory_csv import COLUMNS, CONTROLLED_COLUMNS, write_csv_stream
from octarm_app.live import engine as eng

RNG = np.random.default_rng(7)


def table(rows: int, width: int = len(COLUMNS)) -> np.ndarray:
    out = RNG.standard_normal((rows, width))
    out[:, 0] = np.arange(rows) * 0.005
    return out


def chunks_of(data: np.ndarray, size: int = 500):
    return (data[a : a + size] for a in range(0, len(data), size))


def plain_csv(data: np.ndarray, columns=COLUMNS) -> tuple[bytes, int, str]:
    buf = io.BytesIO()
    rows, sha = write_csv_stream(chunks_of(data), buf, columns)
    return buf.getvalue(), rows, sha


def test_gzip_stream_holds_exactly_the_csv_the_writer_makes():
    data = table(3_333)
    expected, rows, sha = plain_csv(data)
    result = StreamResult()
    pieces = list(csv_gz_stream(chunks_of(data), COLUMNS, result))
    assert len(pieces) > 3  # streamed, not built whole
    assert gzip.decompress(b"".join(pieces)) == expected
    assert (result.rows, result.sha256) == (rows, sha) and rows == 3_333


def test_zip_stream_is_a_valid_zip_with_its_sidecar():
    data = table(2_001, len(CONTROLLED_COLUMNS))
    expected, rows, sha = plain_csv(data, CONTROLLED_COLUMNS)
    params = load_preset("octarm_interactive").params
    result = StreamResult()
    blob = b"".join(
        run_zip_stream(chunks_of(data), "run", params, {"method": "adaptive"}, CONTROLLED_COLUMNS, result)
    )
    archive = zipfile.ZipFile(io.BytesIO(blob))
    assert archive.testzip() is None
    assert archive.read("run.csv") == expected
    meta = json.loads(archive.read("run.json"))
    assert meta["csv"] == {"file": "run.csv", "rows": rows, "sha256": sha}
    assert meta["q0"] == data[0, 1:7].tolist()
    assert (result.rows, result.sha256) == (rows, sha)


def test_a_stream_of_the_wrong_width_fails_with_the_widths():
    with pytest.raises(ValueError, match="rows of 35 numbers under a header of 24 columns"):
        b"".join(csv_gz_stream(chunks_of(table(10, 35)), COLUMNS))


def test_closing_a_stream_early_stops_its_formatting_thread():
    pulled = []

    def endless():
        while True:
            pulled.append(1)
            yield table(100)

    pieces = formatted_pieces(endless(), COLUMNS)
    next(pieces), next(pieces)
    pieces.close()
    time.sleep(0.5)
    settled = len(pulled)
    time.sleep(0.5)
    assert len(pulled) == settled  # nothing pulls chunks any more
    assert not any(t.name == "octarm-csv-format" and t.is_alive() for t in threading.enumerate())


# --------------------------------------------------------------------------- the HTTP server


@pytest.fixture
def files():
    server = FileServer("127.0.0.1", 0).start()
    yield server
    server.stop()


def get(server: FileServer, path: str, method: str = "GET") -> tuple[int, dict, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    conn.request(method, path)
    response = conn.getresponse()
    body = response.read()
    conn.close()
    return response.status, dict(response.getheaders()), body


def test_an_offer_is_served_once_as_an_attachment(files):
    path = files.offer("octarm_trajectory.csv.gz", "application/gzip", lambda: iter([b"abc", b"", b"def"]))
    status, headers, body = get(files, path)
    assert status == 200 and body == b"abcdef"
    assert headers["Content-Disposition"] == 'attachment; filename="octarm_trajectory.csv.gz"'
    assert headers["Content-Type"] == "application/gzip"
    assert get(files, path)[0] == 404  # once only


@pytest.mark.parametrize(
    "path", ["/", "/download/", "/download/nope", "/../etc/passwd", "/download/../download/x", "/index.html"]
)
def test_anything_but_an_offered_token_is_not_found(files, path):
    files.offer("x.csv.gz", "application/gzip", lambda: iter([b"secret"]))
    status, _, body = get(files, path)
    assert status == 404 and b"secret" not in body


def test_only_get_is_served(files):
    path = files.offer("x.csv.gz", "application/gzip", lambda: iter([b"x"]))
    assert get(files, path, "POST")[0] == 405
    assert get(files, path, "PUT")[0] == 405
    assert get(files, path)[0] == 200  # the refused methods did not use it up


def test_an_offer_expires(files, monkeypatch):
    path = files.offer("x.csv.gz", "application/gzip", lambda: iter([b"x"]))
    later = time.monotonic() + file_server.OFFER_SECONDS + 1
    monkeypatch.setattr(file_server.time, "monotonic", lambda: later)
    assert get(files, path)[0] == 404


def test_tokens_are_unguessable_and_distinct(files):
    paths = {files.offer("x", "text/plain", lambda: iter([b""])) for _ in range(file_server.MAX_OFFERS)}
    assert len(paths) == file_server.MAX_OFFERS
    assert all(len(p) - len(file_server.PREFIX) >= 40 for p in paths)  # 32 random bytes, base64


def test_a_stream_that_fails_leaves_an_incomplete_transfer_not_a_file(files):
    def broken():
        yield b"first"
        raise RuntimeError("recording reset")

    path = files.offer("x.csv.gz", "application/gzip", broken)
    with pytest.raises(http.client.IncompleteRead):
        get(files, path)


def test_the_fetch_script_takes_only_a_server_path():
    html = fetch_script(8081, "/download/abc_DEF-123")
    assert ":8081/download/abc_DEF-123'" in html and "location.hostname" in html
    with pytest.raises(AssertionError):
        fetch_script(8081, "/download/x'+alert(1)+'")


# --------------------------------------------------------------------------- the app's buttons


class FakeClient:
    def __init__(self):
        self.sent: list[tuple[str, bytes]] = []

    def send_file_download(self, name, data, save_immediately=False):
        self.sent.append((name, data))


class FakeEvent:
    def __init__(self, client):
        self.client = client


def _buttons(engine) -> Downloads:
    """The download buttons' logic on ``engine``, without a viser server (the websocket path)."""
    downloads = Downloads.__new__(Downloads)
    downloads._engine, downloads._files, downloads._busy = engine, None, threading.Lock()
    downloads._notify = lambda *a: None
    return downloads


def test_a_session_that_used_a_controller_downloads_its_controller_columns(files):
    """The download writes the columns the recording has: after a controller ran, the target,
    reference and tip-error columns too (a narrower header would refuse the rows)."""
    engine = eng.SimEngine(load_preset("octarm_interactive"))
    engine._apply(eng.SetControlMode("tip_impedance"))
    engine._apply(eng.SetTarget(0.7, 0.2))
    engine._apply(eng.Step(0.2))
    downloads = _buttons(engine)
    client = FakeClient()
    downloads._send(FakeEvent(client), "x.csv.gz", "application/gzip", downloads._csv)
    ((_, data),) = client.sent
    header = gzip.decompress(data).split(b"\n", 1)[0].decode()
    assert header.split(",") == list(CONTROLLED_COLUMNS)
    downloads._send(FakeEvent(client), "x.zip", "application/zip", downloads._zip)
    archive = zipfile.ZipFile(io.BytesIO(client.sent[-1][1]))
    assert archive.read("octarm_trajectory.csv").split(b"\n", 1)[0].decode().split(",") == list(
        CONTROLLED_COLUMNS
    )


def test_a_session_with_a_world_downloads_its_world_columns_both_ways(files):
    """A controlled session with an obstacle and a pull: both buttons, through viser's websocket and
    through the download server, write the controller's columns, then the obstacle's contact and the
    pull's force, with their units and the sidecar's note of how they are filled."""
    engine = eng.SimEngine(load_preset("octarm_interactive"))
    engine._apply(eng.SetControlMode("tip_impedance"))
    engine._apply(eng.SetTarget(0.7, 0.2))
    engine._apply(eng.UpdateParams({"obstacles": (Disc(center=(0.6, 0.06), radius=0.05),)}))
    engine._apply(eng.StartPull(2, 1.0, 0.6, 0.4))
    engine._apply(eng.Step(0.2))
    world = ["contact1_fx", "contact1_fz", "contact1_points", "pull_fx", "pull_fz"]
    downloads = _buttons(engine)
    client = FakeClient()
    downloads._send(FakeEvent(client), "x.csv.gz", "application/gzip", downloads._csv)
    ((_, data),) = client.sent
    assert gzip.decompress(data).split(b"\n", 1)[0].decode().split(",") == [*CONTROLLED_COLUMNS, *world]
    downloads._send(FakeEvent(client), "x.zip", "application/zip", downloads._zip)
    archive = zipfile.ZipFile(io.BytesIO(client.sent[-1][1]))
    meta = json.loads(archive.read("octarm_trajectory.json"))
    units = {c["name"]: c["unit"] for c in meta["columns"]}
    assert [units[n] for n in world] == ["N", "N", "1", "N", "N"]
    assert meta["world_columns"]["obstacles"] == 1 and meta["world_columns"]["pull"] is True
    status, _, body = get(files, files.offer(CSV_NAME, "application/gzip", downloads._csv))
    assert status == 200 and body == data  # the same file, over plain HTTP
