"""How smoothly the live page follows a real-time run: start ``make mission``'s
run (five_pose, realtime, ``--warp``, ``--view``), watch it in headless
Chromium (`view.browser`) to its end, and print the page's frame intervals
(``window.phoenixView.gapsMs``, wall ms) and the simulated time each frame
advanced (``stepsS``, s), as median / p95 / max, with the run's own summary
line (its real-time factor says whether the run kept up with the warp).

    python -m view.smoothness --warp 50 [--runs DIR]
"""

from __future__ import annotations

import argparse
import json
import queue
import statistics
import subprocess
import sys
import threading
import time

from view.browser import Browser

#: Wall s allowed for the run to print its view URL and for the page to draw.
START_TIMEOUT_S = 120.0
#: Wall s allowed for the whole run.
RUN_TIMEOUT_S = 600.0


def _pct(values: list, p: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(p * len(v)))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--warp", type=float, default=50.0, help="real-time warp of the run (default 50)")
    ap.add_argument("--mission", default="five_pose")
    ap.add_argument("--runs", default=None, help="runs folder (default: the project's runs/)")
    args = ap.parse_args(argv)
    cmd = [sys.executable, "-m", "tools.mission", "--mission", args.mission, "--mode", "realtime",
           "--warp", str(args.warp), "--view", "--no-figures"] + (["--runs", args.runs] if args.runs else [])
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    out, url, t0 = [], None, time.monotonic()
    try:
        while url is None:
            line = lines.get(timeout=START_TIMEOUT_S)
            out.append(line)
            if line.startswith("view: http"):
                url = line.split()[1]
        with Browser(timeout_s=START_TIMEOUT_S) as b:
            b.open(url)
            b.wait_for("window.phoenixView && window.phoenixView.frames > 2", START_TIMEOUT_S)
            rec = None
            while rec is None or (proc.poll() is None and time.monotonic() - t0 < RUN_TIMEOUT_S):
                time.sleep(0.5)
                rec = json.loads(b.eval("JSON.stringify({g: window.phoenixView.gapsMs, "
                                        "s: window.phoenixView.stepsS, f: window.phoenixView.frames})"))
        proc.wait(timeout=RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    while not lines.empty():
        out.append(lines.get())
    g, s = rec["g"], rec["s"]
    print(json.dumps({"frames": rec["f"],
                      "frame_interval_ms": [statistics.median(g), _pct(g, 0.95), max(g)],
                      "sim_step_per_frame_s": [statistics.median(s), _pct(s, 0.95), max(s)]}))
    print("".join(x for x in out if "real-time factor" in x or ": SUCCESS" in x or ": FAILURE" in x), end="")
    return 0 if proc.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
