"""One run as the operator's view holds it: ticks, sonar returns, fixes.

Filled either live, from the run's own messages (``view_tick`` from the world,
``view_fix`` from the execution level, bridge/schema.json), or once from a run
folder's logs for a replay (`load_run`). Both give the same model for the same
run (tests/test_view.py), so the page does not know which it shows.
"""

from __future__ import annotations

import bisect
import json
import math
import os

from .scene import SigmaTracker, ping_point, scene

#: Per-tick columns sent to the page, in this order (SI units, radians);
#: ``head_center``/``head_width`` are null in a replay (the logs do not keep them).
#: A planned path (when the tactical level publishes one) would be one more
#: column holding a list of [X, Y] points.
TICK_COLUMNS = ("t", "phase", "mode", "X", "Y", "psi", "r", "depth", "X_hat", "Y_hat",
                "X_com", "Y_com", "psi_com", "v_ls", "v_rs", "v_blr", "v_slr", "v_vert",
                "head_center", "head_width")
#: Columns of a return: time (s), tank-frame point (m), head bearing (rad, body).
PING_COLUMNS = ("t", "x", "y", "bearing")
#: Columns of a fix: detection and application times (s), position (m), eq 27 sigma (m, m, rad).
FIX_COLUMNS = ("t_detect", "t_applied", "X_v", "Y_v", "sigma_x", "sigma_y", "sigma_psi")


class RunModel:
    """The ticks, returns and fixes of one run, in arrival order."""

    def __init__(self, scene_dict: dict):
        self.scene = scene_dict
        self.ticks: list[list] = []
        self._t: list[float] = []
        self.pings: list[list] = []
        self.fixes: list[list] = []
        #: fixes whose detection tick has not come yet (live, the world's and the
        #: execution level's messages arrive on two connections, in either order)
        self._waiting: list[tuple] = []
        th = scene_dict["thresholds"]
        self._sigma = SigmaTracker(th["w_e"], th["w_edot"])

    # -- filling -----------------------------------------------------------
    def add_tick(self, row: dict, pings=()) -> None:
        """One tick: ``row`` has every `TICK_COLUMNS` key; ``pings`` the
        (t, bearing, range) of the returns made in [t_k, t_k+1), drawn from
        the pose at t_k (no return: range 0, not kept)."""
        self.ticks.append(_finite([row.get(k) for k in TICK_COLUMNS]))
        self._t.append(row["t"])
        sx, sy = self.scene["sonar_x_m"], self.scene["sonar_y_m"]
        for pt, bearing, rng in pings:
            if rng > 0 and math.isfinite(rng):
                x, y = ping_point(row["X"], row["Y"], row["psi"], bearing, rng, sx, sy)
                self.pings.append([pt, x, y, bearing])
        while self._waiting and max(self._waiting[0][0], self._waiting[0][1]) <= row["t"] + 1e-9:
            self._fix(*self._waiting.pop(0))

    def add_view_tick(self, msg: dict) -> None:
        """A ``view_tick`` message."""
        row = {k: msg.get(k) for k in TICK_COLUMNS}
        self.add_tick(row, zip(msg["ping_t"], msg["ping_bearing"], msg["ping_range"]))

    def tick_at(self, t: float) -> list | None:
        """The last tick at or before ``t`` (s), or None."""
        i = bisect.bisect_right(self._t, t + 1e-9) - 1
        return self.ticks[i] if i >= 0 else None

    def add_fix(self, t_detect: float, t_applied: float, X_v: float, Y_v: float) -> None:
        """A fix; its eq 27 sigma against the set-point and heading at ``t_detect``
        and the yaw rate at ``t_applied`` (kept back until that tick has come;
        `flush` at the end)."""
        if self._waiting or not self._t or self._t[-1] < max(t_detect, t_applied) - 1e-9:
            self._waiting.append((t_detect, t_applied, X_v, Y_v))
        else:
            self._fix(t_detect, t_applied, X_v, Y_v)

    def flush(self) -> None:
        """Take the fixes still kept back (the run's last ticks never came)."""
        while self._waiting:
            self._fix(*self._waiting.pop(0))

    def _fix(self, t_detect: float, t_applied: float, X_v: float, Y_v: float) -> None:
        row = self.tick_at(t_detect)
        if row is None:
            s = (math.nan,) * 3
        else:
            c = dict(zip(TICK_COLUMNS, row))
            # the yaw rate of the tick that applied the fix: the executive's (the fix event's r)
            now = self.tick_at(t_applied)
            r = dict(zip(TICK_COLUMNS, now))["r"] if now is not None else c["r"]
            s = self._sigma.fix(t_detect, X_v, Y_v, c["X_com"], c["Y_com"], c["psi_com"], c["psi"], r)
        self.fixes.append([t_detect, t_applied, X_v, Y_v, *s])

    # -- for the page ----------------------------------------------------------
    def since(self, cursor: tuple[int, int, int]) -> tuple[dict, tuple[int, int, int]]:
        """What arrived after ``cursor`` (counts of ticks, returns, fixes already
        sent) and the new cursor."""
        a, b, c = cursor
        data = {"ticks": self.ticks[a:], "pings": self.pings[b:], "fixes": [_finite(f) for f in self.fixes[c:]]}
        return data, (len(self.ticks), len(self.pings), len(self.fixes))


def _finite(row: list) -> list:
    return [x if not isinstance(x, float) or math.isfinite(x) else None for x in row]


def hello(scene_dict: dict, mode: str, source: str) -> dict:
    """The page's first message: what it shows and how the data is laid out."""
    return {"kind": "hello", "mode": mode, "source": source, "scene": scene_dict,
            "tick_columns": TICK_COLUMNS, "ping_columns": PING_COLUMNS, "fix_columns": FIX_COLUMNS}


# -- replay: a run folder ---------------------------------------------------------
class RunFolderError(ValueError):
    """A folder that is not a run folder (names what is missing)."""


def load_run(run_dir: str) -> RunModel:
    """A finished (or half-written) run folder as a model: ``scenario.json``,
    ``telemetry.csv``, ``sonar.csv``, ``fixes.csv``; nothing else is read and
    nothing is written. A torn last line (the writer died) is dropped.

    Raises
    ------
    RunFolderError
        No such folder, or no ``scenario.json`` or ``telemetry.csv`` in it.
    """
    from tools.report import read_csv
    if not os.path.isdir(run_dir):
        raise RunFolderError(f"{run_dir}: no such run folder")
    for name in ("scenario.json", "telemetry.csv"):
        if not os.path.isfile(os.path.join(run_dir, name)):
            raise RunFolderError(f"{run_dir}: no {name} (not a run folder, or the run never started)")
    with open(os.path.join(run_dir, "scenario.json"), encoding="utf-8") as fh:
        try:
            resolved = json.load(fh)["resolved"]
        except (json.JSONDecodeError, KeyError) as exc:
            raise RunFolderError(f"{run_dir}/scenario.json: unreadable ({exc})") from None
    model = RunModel(scene(resolved))
    tele = read_csv(os.path.join(run_dir, "telemetry.csv"))
    sonar = read_csv(os.path.join(run_dir, "sonar.csv"))
    fixes = read_csv(os.path.join(run_dir, "fixes.csv"))
    times = [r["t"] for r in tele]
    # the returns of [t_k, t_k+1) go with tick k, as the world publishes them
    per_tick: list[list] = [[] for _ in tele]
    t_after = times[-1] + model.scene["dt_s"] if times else 0.0    # the last tick's interval ends
    for p in sonar:
        k = bisect.bisect_right(times, p["t"] + 1e-9) - 1
        if 0 <= k < len(tele) and p["t"] < t_after - 1e-9:
            per_tick[k].append((p["t"], p["bearing"], p["range"] if p.get("valid", 1) else 0.0))
    for row, pings in zip(tele, per_tick):
        row = dict(row, head_center=None, head_width=None)
        model.add_tick(row, pings)
    for f in fixes:
        model.add_fix(f["t_detect"], f["t_applied"], f["X_v"], f["Y_v"])
    model.flush()
    return model
