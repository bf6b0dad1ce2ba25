"""The benchmark's side of the server process (app/hooks.py): start it, send it requests, stop it."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Client
from pathlib import Path

from common import child_env, end_process

ENTRY = Path(__file__).resolve().parent.parent / "bench_app.py"


class Server:
    """``bench_app.py --child`` in a subprocess, with a request channel to its measuring hooks.

    Its output goes to ``server.log`` in ``workdir``; the end of it is quoted when it fails.
    """

    def __init__(self, preset: str, workdir: Path, start_timeout: float = 120.0):
        key = os.urandom(16).hex()
        ctl = workdir / "ctl.port"
        self.log_path = workdir / "server.log"
        self._log = open(self.log_path, "wb")  # noqa: SIM115 (closed in close())
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, str(ENTRY), "--child", str(ctl), "--preset", preset],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=child_env(OCTARM_BENCH_KEY=key),
        )
        self.pid = self.proc.pid
        deadline = time.monotonic() + start_timeout
        while not ctl.exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the server subprocess did not start:\n{self.log()}")
            time.sleep(0.02)
        self.conn = Client(("127.0.0.1", int(ctl.read_text())), authkey=bytes.fromhex(key))
        self._rpc_lock = threading.Lock()

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-4000:]
        except OSError:
            return ""

    def rpc(self, request: str, /, timeout: float = 30.0, **kwargs):
        """One request to `hooks.Requests`, waiting ``timeout`` s for its answer (RuntimeError if none)."""
        with self._rpc_lock:
            self.conn.send((request, kwargs))
            if not self.conn.poll(timeout):
                raise RuntimeError(f"server request {request!r} timed out\n{self.log()}")
            status, value = self.conn.recv()
        if status != "ok":
            raise RuntimeError(f"server request {request!r} failed: {value}")
        return value

    def snap(self) -> dict:
        return self.rpc("snap")

    def command(self, name: str, value: float | None = None) -> bool:
        return self.rpc("command", name=name, value=value)

    def close(self) -> None:
        """Ask serve() to stop; end the process if it does not within 30 s."""
        try:
            if self.proc.poll() is None:
                self.rpc("stop", timeout=5.0)
        except Exception:
            pass
        end_process(self.proc, grace=30.0)
        self._log.close()
