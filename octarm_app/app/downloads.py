"""The Data folder's downloads: the recording as ``.csv.gz``, or the run as a zip with its sidecar.

With a `FileServer` (what `serve` runs) a click offers the file there and
tells only the clicking browser to fetch it (`file_server.fetch_script`): the
file is formatted, compressed and sent as one stream while the engine keeps
running. Without one (an `ArmApp` built by hand) the bytes go through viser's
websocket, which is correct but several times slower for large recordings.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator

import viser

from ..io.downloads import csv_gz_stream, run_zip_stream
from ..live import engine as eng
from .file_server import FileServer, fetch_script

CSV_NAME = "octarm_trajectory.csv.gz"
ZIP_NAME = "octarm_trajectory.zip"
TRIGGER_SECONDS = 30.0  # the hidden element that starts a fetch is removed after this


class Downloads:
    def __init__(
        self,
        server: viser.ViserServer,
        engine: eng.SimEngine,
        files: FileServer | None,
        guarded: Callable,
        notify: Callable,
    ):
        self._engine = engine
        self._files = files
        self._notify = notify
        self._busy = threading.Lock()  # the websocket path: one file built at a time
        self.csv = server.gui.add_button("Download CSV (.csv.gz)")
        self.csv.on_click(guarded(lambda event: self._send(event, CSV_NAME, "application/gzip", self._csv)))
        self.run = server.gui.add_button("Download run: CSV + metadata (.zip)")
        self.run.on_click(guarded(lambda event: self._send(event, ZIP_NAME, "application/zip", self._zip)))

    def _csv(self) -> Iterator[bytes]:
        export, chunks = self._engine.export()
        return csv_gz_stream(chunks, export.columns)

    def _zip(self) -> Iterator[bytes]:
        export, chunks = self._engine.export()
        return run_zip_stream(chunks, "octarm_trajectory", export.params, export.info, export.columns)

    def _send(self, event, filename: str, content_type: str, stream: Callable[[], Iterator[bytes]]) -> None:
        client = event.client
        if client is None:
            return
        if self._files is not None:
            # The rows are read when the browser fetches, a few ms from now, not at the click.
            path = self._files.offer(filename, content_type, stream)
            trigger = client.gui.add_html(fetch_script(self._files.port, path))
            timer = threading.Timer(TRIGGER_SECONDS, trigger.remove)
            timer.daemon = True
            timer.start()
            return
        if not self._busy.acquire(blocking=False):
            self._notify(client, "Download", "another download is being prepared; try again in a moment")
            return
        try:
            data = b"".join(stream())
        finally:
            self._busy.release()
        client.send_file_download(filename, data, save_immediately=True)
