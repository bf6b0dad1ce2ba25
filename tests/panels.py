"""The Runs folder on a real viser server and engine, without a browser (tests of the panels)."""

from __future__ import annotations

import contextlib
import io

import viser

from octarm_app import load_preset
from octarm_app.app.runs import RunsPanel
from octarm_app.live import engine as eng


class Client:
    """A browser's handle as the panels use it: notifications are kept in ``notes``."""

    def __init__(self):
        self.notes = []

    def add_notification(self, title, body, **kw):
        self.notes.append((title, body))


def runs_panel():
    """Yields (RunsPanel, its engine on the default preset, the commands it posted, in order)."""
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    engine = eng.SimEngine(load_preset("octarm_interactive"))
    applied = []

    def post(event, command):
        applied.append(command)
        engine._apply(command)

    def notify(client, title, body):
        client.add_notification(title, body)

    yield RunsPanel(server, engine, post, notify), engine, applied
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()
