"""The parts of bench_app.py, the benchmark of the browser app.

- `hooks`: the server process, the real `octarm_app.app.serve` with measuring
  hooks, answering requests from the benchmark;
- `server`: the benchmark's side of that process;
- `browser`: headless Chromium with counters inside the page (`page_counters.js`);
- `cpu`: CPU use of the server's threads and of Chromium's processes;
- `measure`: the measurements, in the order one run makes them;
- `report`: the rows of the table and its header.

This module holds what they share: the scenario and the targets of the app.
"""

PRESET = "straight_start"  # sine inputs on the curvatures: the arm never stops moving
VIEWPORT = (1280, 800)
SMALL_VIEWPORT = (320, 240)

TARGET_RTF = 1.0
RTF_TOLERANCE = 0.01  # PASS if |RTF - 1| <= 1 %
TARGET_UPDATES = 30.0  # scene updates per second reaching the client
UPDATES_TOLERANCE = 1.0  # PASS if >= 29 /s (the server publishes every 1/30 s)
TARGET_LATENCY_S = 0.050  # judged on the 95th percentile
