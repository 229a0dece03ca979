#!/usr/bin/env python
"""The expression designer's frame rate and input-to-image latency in real headless Chromium.

Usage::

    python bench/designer_speed.py [--seconds 8] [--size 512] [--repeats 2] [--modes latest exact queue]
                                   [--rate 60] [--json out.json]

For each mode (interleaved, the order rotating from repeat to repeat):

1. the real server as a subprocess, ``python -m facsim design --no-browser --port P``, waited for on
   ``/healthz``; Debian's Chromium through Playwright (``$FACSIM_CHROMIUM``, default ``/usr/bin/chromium``);
2. the page opened at ``?size=SIZE`` and its first frame awaited (the renderer and the skin calibration warm);
3. a scripted cursor path: the mouse is pressed on the domain control map and moved ``--rate`` times a second
   along a figure of eight through all four quadrants (every pole and the neutral centre), for ``--seconds``;
4. from the page's own counters (``window.facsimDesigner.stats``): frames drawn per second over the path,
   and for every input event the time from the event to the requestAnimationFrame after the first frame
   showing a state at least that new was put on the canvas (so a dropped state is charged until a newer face
   is shown); inputs folded into a later request; the server's time per frame.

Modes: ``latest`` is the page as shipped: up to three requests in flight, inputs folded, the server skipping
a request when a newer one from the page waits, preview frames (no multisampling) while the cursor moves and
the exact frame 120 ms after it rests (reported as ``settle``: last input to the exact frame on the canvas);
``exact`` is the same with exact (4x MSAA) frames throughout; ``one`` and ``two`` are ``latest`` with one or
two requests in flight; ``queue`` is the naive peer this design avoids: every input gets its own exact frame,
drawn in order. The other modes are options of the page's ``startDesigner`` (``designer.js``) that the page as
served never sets: for them Playwright answers the page's request for its boot module (``static/boot.js``)
with one that starts the designer with the mode's options (:data:`MODES`).

Targets (issue 7): at least 20 frames/s at 512 x 512, p95 input-to-image at most 100 ms, frames dropped not
queued (``queue``'s latency grows with the path's length; ``latest``'s does not).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = os.environ.get("FACSIM_CHROMIUM", "/usr/bin/chromium")
#: Each mode's options of startDesigner (study/designer/web/designer.js); None: the page's own boot.
MODES = {"latest": None, "exact": {"exactOnly": True}, "one": {"maxInflight": 1}, "two": {"maxInflight": 2},
         "queue": {"queue": True}}


def boot_module(options: dict) -> str:
    """A boot module for the designer page that starts it with ``options``."""
    return f'import {{ startDesigner }} from "./designer.js";\nstartDesigner({json.dumps(options)});\n'


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(port: int) -> subprocess.Popen:
    from study.commands import wait_until_up

    proc = subprocess.Popen([sys.executable, "-m", "facsim", "design", "--no-browser", "--port", str(port)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if wait_until_up(f"http://127.0.0.1:{port}", timeout=60, proc=proc) != "up":
        proc.kill()
        raise SystemExit(f"the designer did not start: {proc.stderr.read()[-2000:]}")
    return proc


def percentile(values, q):
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def run_mode(browser, port: int, mode: str, seconds: float, size: int, rate: float) -> dict:
    page = browser.new_page(viewport={"width": 1400, "height": 950})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    booted = []
    if MODES[mode] is not None:
        body = boot_module(MODES[mode])

        def serve_boot(route):
            booted.append(route.request.url)
            route.fulfill(status=200, content_type="text/javascript; charset=utf-8", body=body,
                          headers={"cache-control": "no-store"})

        page.route("**/static/boot.js", serve_boot)
    page.goto(f"http://127.0.0.1:{port}/?size={size}")
    page.wait_for_function("() => window.facsimDesigner && window.facsimDesigner.stats.frames >= 1", timeout=120000)
    if MODES[mode] is not None and not booted:
        raise SystemExit(f"mode {mode}: the page did not load its boot module from static/boot.js")
    page.wait_for_timeout(300)
    page.evaluate("() => { const s = window.facsimDesigner.stats; s.inputs = 0; s.frames = 0; s.latencies = [];"
                  " s.renderMs = []; s.frameTimes = []; s.skipped = 0; s.stale = 0; s.requests = 0; s.settle = [];"
                  " s.exactFrames = 0; s.timeline = []; }")
    box = page.locator("#pad").bounding_box()
    cx, cy, r = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2, 0.46 * box["width"]
    page.mouse.move(cx, cy)
    page.mouse.down()
    n = int(seconds * rate)
    t0 = time.perf_counter()
    for i in range(n):
        a = 2 * math.pi * i / (rate * 4)  # one figure of eight every 4 s
        page.mouse.move(cx + r * math.sin(a), cy + r * math.sin(a) * math.cos(a) * 2)
        delay = t0 + (i + 1) / rate - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    page.mouse.up()
    path_s = time.perf_counter() - t0
    start = page.evaluate("() => performance.now()") - path_s * 1000
    # wait for the last frames to land (bounded: queue mode may be far behind)
    deadline = time.perf_counter() + (120 if mode == "queue" else 10)
    while time.perf_counter() < deadline:
        done = page.evaluate("() => { const d = window.facsimDesigner; return d.stats.latencies.length >= d.stats.inputs"
                             " && d.exact(); }")
        if done:
            break
        time.sleep(0.1)
    st = page.evaluate("() => window.facsimDesigner.stats")
    in_path = [t for t in st["frameTimes"] if start <= t <= start + path_s * 1000]
    page.close()
    lat = st["latencies"]
    shown = [t[1] + t[2] + t[3] for t in st["timeline"]]  # a drawn frame's request sent -> shown
    return {"mode": mode, "size": size, "path_s": round(path_s, 2), "inputs": st["inputs"],
            "input_rate": round(st["inputs"] / path_s, 1),
            "request_to_shown_ms": {"p50": round(percentile(shown, 0.5), 1), "p95": round(percentile(shown, 0.95), 1)},
            "frames": st["frames"], "fps": round(len(in_path) / path_s, 2),
            "latency_ms": {"p50": round(percentile(lat, 0.5), 1), "p95": round(percentile(lat, 0.95), 1),
                           "p99": round(percentile(lat, 0.99), 1), "max": round(max(lat or [float("nan")]), 1),
                           "measured": len(lat)},
            "inputs_folded": st["inputs"] - st["requests"], "exact_frames": st["exactFrames"],
            "settle_ms": [round(x, 1) for x in st["settle"]],
            "frame_ms": {part: round(percentile([t[k] for t in st["timeline"]], 0.5), 1)
                         for k, part in ((1, "to_headers"), (4, "server_wait"), (5, "server_total"), (2, "transfer"),
                                         (3, "draw"))},
            "server_skipped": st["skipped"], "render_ms_median": round(percentile(st["renderMs"], 0.5), 1),
            "page_errors": errors}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--modes", nargs="+", default=["latest", "exact", "queue"], choices=list(MODES))
    ap.add_argument("--rate", type=float, default=60.0, help="cursor moves per second (default 60)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    port = free_port()
    server = start_server(port)
    results = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
            for rep in range(args.repeats):
                k = rep % len(args.modes)
                for mode in args.modes[k:] + args.modes[:k]:
                    res = run_mode(browser, port, mode, args.seconds, args.size, args.rate)
                    res["repeat"] = rep
                    results.append(res)
                    lat = res["latency_ms"]
                    print(f"{mode:7s} {res['size']}px  {res['input_rate']:5.1f} moves/s  {res['fps']:5.1f} frames/s  "
                          f"input->image p50 {lat['p50']:6.1f} "
                          f"p95 {lat['p95']:6.1f} p99 {lat['p99']:6.1f} max {lat['max']:7.1f} ms  "
                          f"{res['inputs']} inputs, {res['frames']} frames ({res['exact_frames']} exact), server "
                          f"{res['render_ms_median']} ms/frame, settle {res['settle_ms'][-1:]} ms; request->shown "
                          f"{res['request_to_shown_ms']}; median per frame {res['frame_ms']}", flush=True)
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=20)
    if args.json:
        args.json.write_text(json.dumps({"cpus": os.cpu_count(), "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
