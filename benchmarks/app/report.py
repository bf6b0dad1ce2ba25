"""The table of bench_app.py (sections 1-5, from an `AppRun`) and the header above it."""

from __future__ import annotations

import math
import time

from common import Table, load_average, machine_summary, versions_line

from . import (
    RTF_TOLERANCE,
    SMALL_VIEWPORT,
    TARGET_LATENCY_S,
    TARGET_RTF,
    TARGET_UPDATES,
    UPDATES_TOLERANCE,
    VIEWPORT,
)
from .browser import gaps
from .measure import AppRun

UPDATES_FLOOR = TARGET_UPDATES - UPDATES_TOLERANCE


# ---- statistics ----------------------------------------------------------------------


def quantile(values, q: float) -> float:
    """The q-quantile (linear between order statistics) of the values that are not None or nan."""
    xs = sorted(v for v in values if v is not None and not math.isnan(v))
    if not xs:
        return math.nan
    pos = q * (len(xs) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def ms(x: float) -> str:
    return "n/a" if x is None or math.isnan(x) else f"{x * 1e3:.1f} ms"


def mstats(values) -> str:
    """median / p95 / max in ms."""
    vals = [v for v in values if v is not None]
    if not vals:
        return "n/a"
    return f"{ms(quantile(vals, 0.5))} / {ms(quantile(vals, 0.95))} / {ms(max(vals))} (n = {len(vals)})"


# ---- 1. real time --------------------------------------------------------------------


def realtime_rows(table: Table, run: AppRun) -> None:
    w, ready = run.window, run.ready
    where = f"headless Chromium at {VIEWPORT[0]}x{VIEWPORT[1]}" if run.browser else "no browser"
    table.section(
        f"1. Real time at 1x over {w['wall']:.0f} s, {where}, preset {ready['preset']!r} "
        f"(input source {ready['input_source']}), started by {run.played_from}"
    )
    table.add(
        "real-time factor (engine's simulated time / wall time)",
        f"{w['rtf']:.3f}x ({w['sim']:.2f} s simulated in {w['wall']:.2f} s)",
        "1.00x (+-1 %)",
        abs(w["rtf"] - TARGET_RTF) <= RTF_TOLERANCE,
    )
    per_second = w["per_second"]
    table.add(
        "  1 s windows: median / min / max",
        f"{quantile(per_second, 0.5):.3f}x / {min(per_second):.3f}x / {max(per_second):.3f}x",
    )
    table.add(
        f"engine re-synchronisations (lag > {ready['MAX_LAG_SECONDS']:g} s)",
        f"{w['resyncs']}",
        "0",
        w["resyncs"] == 0,
    )
    readout0, readout1 = w["readouts"]
    if readout0 and readout1:
        span = readout1[0] - readout0[0]
        page_rtf = (readout1[1] - readout0[1]) / span
        # The readout is refreshed every 0.25 s and applied by the page with a frame's delay.
        slack = (0.25 + max(gaps(w["page"]["changes"]) or [0.0])) / span
        table.add(
            "  cross-check: the page's 'simulated time' readout / wall time",
            f"{page_rtf:.3f}x (+-{slack:.3f}: 4 Hz readout, applied once per rendered frame)",
        )
    if w["failure"]:
        table.add("  the simulation paused itself", w["failure"])


# ---- 2. scene updates ----------------------------------------------------------------


def publish_rows(table: Table, pub: dict, wall: float, scene_period: float) -> None:
    """What the server's publisher did: publishes, their cost, catch-ups after a stall, plots."""
    rate = pub["count"] / wall
    table.add(
        f"server: publish_scene calls / s (SCENE_PERIOD = 1/{1 / scene_period:.0f} s)",
        f"{rate:.2f} /s ({pub['count']} in {wall:.1f} s; {pub['changed']} with a new pose)",
        f">= {UPDATES_FLOOR:g} /s",
        rate >= UPDATES_FLOOR,
    )
    table.add("  publish_scene duration median / p95 / max", mstats(pub["durations"]))
    table.add("  interval between publishes median / p95 / max", mstats(pub["intervals"]))
    bursts = sum(1 for x in pub["intervals"] if x < 0.010)
    table.add(
        "  catch-up publishes (< 10 ms after the previous one, after a stall)",
        f"{bursts} ({bursts / max(pub['count'], 1):.0%})",
    )
    if pub["plot_durations"]:
        table.add(
            "  publish_plots (4 uPlots): calls / s; duration median / p95 / max",
            f"{pub['plot_count'] / wall:.1f} /s; {mstats(pub['plot_durations'])}",
        )


def rate_row(table: Table, name: str, rate: float, of: str) -> None:
    """A rate of backbone updates, judged against the scene-update target."""
    table.add(name, f"{rate:.2f} /s ({of})", f">= {UPDATES_FLOOR:g} /s", rate >= UPDATES_FLOOR)


def delivery_rows(table: Table, pub: dict, page: dict, wall: float) -> None:
    """How many backbone updates were sent, handed to the page and applied to its scene; its frames."""
    pub_rate = pub["count"] / wall
    sent_rate = pub["sent"] / wall
    table.add(
        "server: backbone updates written to the page's websocket / s",
        f"{sent_rate:.2f} /s ({sent_rate / pub_rate:.0%} of the publishes, "
        f"{sent_rate * wall / max(pub['changed'], 1):.0%} of those with a new pose); "
        f"{pub['ws_sends'] / wall:.1f} websocket sends /s, {pub['ws_bytes'] / wall / 1e3:.0f} kB/s",
        f">= {UPDATES_FLOOR:g} /s",
        sent_rate >= UPDATES_FLOOR,
    )
    table.add("  time awaiting websocket.send() median / p95 / max", mstats(pub["ws_durations"]))
    rate_row(
        table,
        "client: backbone updates handed to the page (websocket worker -> page) / s",
        page["arrived"],
        f"{page['arrived'] / max(sent_rate, 1e-9):.0%} of those sent",
    )
    table.add("  gap between hand-overs median / p95 / max", mstats(gaps(page["arrivals"])))
    rate_row(
        table,
        "client: distinct backbone point arrays in the scene-tree store / s",
        page["applied"],
        f"{page['applied'] / max(page['arrived'], 1e-9):.0%} of those handed over",
    )
    table.add("  gap between store updates median / p95 / max", mstats(gaps(page["changes"])))


def page_rows(table: Table, page: dict, small: dict | None) -> None:
    """The page's frames, long tasks and messages; the small-viewport diagnostic."""
    table.add(
        "client: rendered frames / s (requestAnimationFrame)",
        f"{page['fps']:.2f} fps (document.hidden = {page['hidden']})",
    )
    table.add(
        "client: main thread busy in long tasks (> 50 ms; Long Tasks API)",
        f"{page['long_task_share']:.0%} of the time; {page['long_tasks']:.1f} long tasks /s, "
        f"longest {ms(page['longest_task'])}",
    )
    table.add(
        "client: all messages / s; message batches / s",
        f"{page['messages']:.1f} /s ({page['scene_messages']:.1f} scene-node updates); "
        f"{page['batches']:.1f} batches /s",
    )
    if small:
        table.add(
            f"  diagnostic, {SMALL_VIEWPORT[0]}x{SMALL_VIEWPORT[1]} viewport (3 s): "
            "fps; sent; handed over; in the store",
            f"{small['fps']:.1f} fps; {small['sent_rate']:.1f} /s; {small['arrived']:.1f} /s; "
            f"{small['applied']:.1f} /s (server publishes {small['publish_rate']:.1f} /s)",
        )


def scene_rows(table: Table, run: AppRun) -> None:
    table.section("2. Scene updates (backbone spline) during the same window")
    w = run.window
    publish_rows(table, w["publish"], w["wall"], run.ready["SCENE_PERIOD"])
    if w["page"]:
        delivery_rows(table, w["publish"], w["page"], w["wall"])
        page_rows(table, w["page"], run.small)
    else:
        table.add("client side", run.skip)


# ---- 3. latency ----------------------------------------------------------------------


def e2e_rows(table: Table, e2e: list[dict], label: str) -> None:
    """Key press -> engine, and where the time goes, from the stamps of `measure.measure_presses`."""
    seen = [r["seen"][0] - r["pressed"] for r in e2e if r["ok"] and r["seen"]]
    missing = len(e2e) - len(seen)
    table.add(
        f"{label}: key press -> engine snapshot shows the new value (1 kHz poll), median / p95 / max",
        mstats(seen) + (f"; {missing} presses never arrived" if missing else ""),
        "p95 < 50 ms",
        missing == 0 and quantile(seen, 0.95) < TARGET_LATENCY_S,
    )

    def span(a: str, b: str) -> str:
        return mstats([r[b] - r[a] for r in e2e if r.get(a) is not None and r.get(b) is not None])

    table.add("  cross-check: key press -> engine applies SetTau (engine hook)", span("pressed", "applied"))
    steps = [
        ("press -> keydown event created in the browser (epoch clocks)", "pressed_wall", "created_wall"),
        ("keydown created -> handled by the page's JS", "created_wall", "handled_wall"),
        ("page handled -> GuiUpdateMessage passed to the websocket worker", "handled_wall", "to_worker_wall"),
        ("passed to the worker -> received by the server's websocket", "to_worker_wall", "received_wall"),
        (
            "received -> SetTau posted by the slider callback (viser thread pool)",
            "received_wall",
            "posted_wall",
        ),
        ("posted -> applied (engine queue)", "posted", "applied"),
    ]
    for name, a, b in steps:
        table.add(f"  of which {name}", span(a, b))
    table.add("  (playwright keyboard.press() call itself)", span("pressed", "press_returned"))


def latency_rows(table: Table, run: AppRun) -> None:
    table.section(
        "3. Latency of a torque change while playing at 1x (in-process: preset schedule drives the arm)"
    )
    lat_wall = [x[0] for x in run.latency if x[2]]
    lat_engine = [x[1] for x in run.latency if x[2]]
    table.add(
        "in-process: post(SetTau) -> wait_applied returns, median / p95 / max",
        mstats(lat_wall),
        "p95 < 50 ms",
        quantile(lat_wall, 0.95) < TARGET_LATENCY_S,
    )
    table.add("  engine's last_command_latency (post -> applied), median / p95 / max", mstats(lat_engine))
    if len(lat_wall) < len(run.latency):
        table.add("  commands not applied within 5 s", f"{len(run.latency) - len(lat_wall)}")
    if run.browser and run.e2e:
        e2e_rows(table, run.e2e, "end to end, tau_1 slider, isolated presses (0.4-0.7 s apart)")
        if run.e2e_rapid:
            e2e_rows(table, run.e2e_rapid, "end to end, rapid presses (0.1-0.2 s apart, like a held key)")
    elif run.browser:
        table.add("end to end", run.e2e_setup)
    else:
        table.add("end to end", run.skip)


# ---- 4. CPU, 5. unpaced --------------------------------------------------------------


def cpu_rows(table: Table, run: AppRun) -> None:
    cpu = run.window["cpu"]
    wall = cpu["wall"]
    table.section(
        f"4. CPU use during the {run.window['wall']:.0f} s window (user + sys from /proc, per wall second)"
    )
    table.add(
        "server process (the subprocess running serve())",
        f"{cpu['server'] / wall:.1%} of one core ({cpu['server']:.2f} s CPU in {wall:.1f} s)",
    )
    for group, secs in sorted(cpu["threads"].items(), key=lambda kv: -kv[1]):
        if secs / wall < 0.001:
            continue
        wait = cpu["waits"].get(group, math.nan)
        table.add(
            f"  {group}",
            f"{secs / wall:.1%}; runnable but waiting for a CPU {wait / wall:.1%} of the time",
        )
    if cpu["browser"]:
        total = sum(v for k, v in cpu["browser"].items() if k.startswith("chromium"))
        table.add("chromium, all processes", f"{total / wall:.1%} of one core")
        for kind, secs in sorted(cpu["browser"].items(), key=lambda kv: -kv[1]):
            if secs / wall >= 0.005:
                table.add(f"  {kind}", f"{secs / wall:.1%}")


def unpaced_value(res: dict) -> str:
    eng_cpu = res["cpu"]["threads"].get("engine thread", math.nan) / res["wall"]
    eng_wait = res["cpu"]["waits"].get("engine thread", math.nan) / res["wall"]
    return (
        f"{res['factor']:.1f}x ({res['sim']:.1f} s in {res['wall']:.1f} s; engine thread on a CPU "
        f"{eng_cpu:.0%}, waiting for one {eng_wait:.0%}; "
        f"server process {res['cpu']['server'] / res['wall']:.0%})"
    )


def unpaced_rows(table: Table, run: AppRun, seconds: float) -> None:
    table.section(f"5. Unpaced engine (SetSpeed(inf)), {seconds:g} s each")
    alone, with_page = run.unpaced_alone, run.unpaced_browser
    table.add("speed factor without a browser (simulated time / wall time)", unpaced_value(alone))
    if with_page:
        table.add(
            "speed factor with the browser connected",
            unpaced_value(with_page) + f"; {with_page['factor'] / alone['factor']:.0%} of the run without",
        )
        table.add(
            "  meanwhile: scene publishes / s; rendered fps",
            f"{with_page['publish_rate']:.1f} /s; {with_page['page']['fps']:.1f} fps",
        )
    else:
        table.add("speed factor with the browser connected", run.skip)
    for res in (alone, with_page):
        if res and res["failure"]:
            table.add("  the unpaced run paused itself", res["failure"])


# ---- the whole -----------------------------------------------------------------------


def table(run: AppRun, unpaced_seconds: float) -> Table:
    """Sections 1-5 of the benchmark."""
    out = Table()
    realtime_rows(out, run)
    scene_rows(out, run)
    latency_rows(out, run)
    cpu_rows(out, run)
    unpaced_rows(out, run, unpaced_seconds)
    return out


def header(run: AppRun) -> str:
    """The machine, the versions, the load, the server's timing constants and the browser."""
    ready = run.ready
    found = dict(ready["versions"])
    if run.browser:
        found["playwright"] = run.browser["playwright"]
        found["Chromium"] = run.browser["Chromium"]
    browser = (
        f"one page, launched and connected in {run.browser['connect_seconds']:.1f} s"
        if run.browser
        else run.skip
    )
    return "\n".join(
        [
            "## octarm_app browser app benchmark",
            "",
            f"- Machine: {machine_summary()}",
            f"- Versions: {versions_line(found)}",
            f"- Load average (1/5/15 min) at start: {run.load_at_start}; at end: {load_average()}",
            f"- Date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}; total benchmark time {run.total:.0f} s",
            f"- Server: `serve()` in a subprocess with measuring hooks, up in {run.startup:.1f} s; "
            f"PHYSICS_DT = {ready['PHYSICS_DT'] * 1e3:g} ms, "
            f"TICK_SECONDS = {ready['TICK_SECONDS'] * 1e3:.2f} ms, "
            f"MAX_LAG_SECONDS = {ready['MAX_LAG_SECONDS']:g} s",
            f"- Browser: {browser}",
            f"- Simulated time at the end: {run.final['t']:.1f} s, "
            f"{run.final['recorded']:,} samples recorded",
        ]
    )
