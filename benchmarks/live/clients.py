"""Table 4 of bench_live.py: browsers agreeing after concurrent edits.

Five protocol-level browsers (tests/viser_ws.py) edit the same sliders of the
real app, run in a spawned child process, at random; the table gives the time
from the last edit until all of them show the engine's values.
"""

from __future__ import annotations

import multiprocessing
import os
import random
import sys
import threading
import time

from common import REPO, fmt_time, log, text_table

from . import STARTUP_TIMEOUT

N_CLIENTS = 5
EDIT_SECONDS = 3.0  # [s] of random edits per round
EDIT_ROUNDS = 3
AGREE_TIMEOUT = 10.0  # [s] after the last edit
EDITED = [f"tau_{i + 1}" for i in range(6)] + ["mass [kg]", "speed factor"]


def _app_child(conn) -> None:
    """The real `serve` in a child process; answers the engine's values of the edited widgets."""
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (serve's messages; the process ends with it)
    import octarm_app.live.engine as eng
    from octarm_app.app import serve

    engines: list = []

    class KeptEngine(eng.SimEngine):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            engines.append(self)

    eng.SimEngine = KeptEngine
    stop = threading.Event()

    def answer() -> None:
        while conn.recv() != "stop":
            s = engines[-1].snapshot()
            values = {f"tau_{i + 1}": float(s.tau_sliders[i]) for i in range(6)}
            conn.send({**values, "mass [kg]": float(s.params.mass), "speed factor": float(s.speed)})
        stop.set()

    def ready(url: str) -> None:
        conn.send(url)
        threading.Thread(target=answer, daemon=True).start()

    serve(host="127.0.0.1", port=0, stop=stop, on_ready=ready)


def edit_round(clients, ranges: dict, seed: int) -> tuple[int, float]:
    """Every client edits random widgets for EDIT_SECONDS; (edits sent, monotonic time of the last one)."""
    sent, last, errors = [0] * len(clients), [0.0] * len(clients), []

    def edit(k: int) -> None:
        rng = random.Random(seed + k)
        deadline = time.monotonic() + EDIT_SECONDS
        try:
            while time.monotonic() < deadline:
                label = rng.choice(EDITED)
                clients[k].set_value(clients[k].find(label).uuid, rng.uniform(*ranges[label]))
                sent[k] += 1
                last[k] = time.monotonic()
                time.sleep(rng.uniform(0.002, 0.03))
        except Exception as exc:
            errors.append(f"client {k}: {type(exc).__name__}: {exc}")

    threads = [threading.Thread(target=edit, args=(k,)) for k in range(len(clients))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise RuntimeError("; ".join(errors))
    return sum(sent), max(last)


def seconds_to_agree(clients, ask, since: float) -> float | None:
    """Seconds after ``since`` until every client shows the engine's value of every edited widget."""
    while time.monotonic() - since < AGREE_TIMEOUT:
        truth = ask()
        agree = True
        for client in clients:
            with client.lock:
                shown = [client.find(label).value for label in EDITED]
            if any(not isinstance(v, (int, float)) or float(v) != truth[k] for v, k in zip(shown, EDITED)):
                agree = False
                break
        if agree:
            return time.monotonic() - since
        time.sleep(0.005)
    return None


def clients_table() -> str:
    log("4. browsers agree after concurrent edits")
    sys.path.insert(0, str(REPO / "tests"))
    try:
        from viser_ws import ViserClient
    except Exception as exc:  # the protocol client lives with the tests
        return f"4. Browsers agree: skipped, tests/viser_ws.py is not usable ({type(exc).__name__}: {exc})"
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_app_child, args=(child,), daemon=True)
    proc.start()
    try:
        if not parent.poll(STARTUP_TIMEOUT):
            raise RuntimeError("the app did not go live")
        url = parent.recv()

        def ask() -> dict:
            parent.send("truth")
            return parent.recv()

        clients = [ViserClient(url) for _ in range(N_CLIENTS)]
        try:
            els = {label: clients[0].find(label) for label in EDITED}
            ranges = {label: (float(el.props["min"]), float(el.props["max"])) for label, el in els.items()}
            rows = []
            for k in range(EDIT_ROUNDS):
                log(f"  round {k + 1}: {N_CLIENTS} clients edit for {EDIT_SECONDS:g} s")
                edits, last = edit_round(clients, ranges, seed=1000 * (k + 1))
                took = seconds_to_agree(clients, ask, last)
                rows.append([str(k + 1), f"{edits:,}", f"{edits / EDIT_SECONDS:.0f}",
                             "never" if took is None else fmt_time(took)])  # fmt: skip
                time.sleep(0.5)
            errors = [e for c in clients for e in c.errors]
        finally:
            for c in clients:
                c.close()
    finally:
        parent.send("stop")
        proc.join(30.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(10.0)
    title = (
        f"4. {N_CLIENTS} protocol clients edit {len(EDITED)} widgets (tau_1..tau_6, mass, speed) at random, "
        f"{EDIT_SECONDS:g} s per round;\n"
        "   time from the last edit until every client shows the engine's values"
        + (f"  [client decode errors: {errors[:3]}]" if errors else "")
    )
    return text_table(["round", "edits", "edits/s", "all clients agree after"], rows, title)
