"""One run as the operator's view holds it: ticks, sonar returns, fixes,
the guidance's plans and each phase's eq 27 completion thresholds.

Filled either live, from the run's own messages (``view_tick`` from the world,
``view_fix`` from the execution level, ``view_plan`` and ``view_phase`` from the
tactical level, bridge/schema.json), or once from a run folder's logs for a
replay (`load_run`). Both give the same model for the same run
(tests/test_view.py), so the page does not know which it shows.
"""

from __future__ import annotations

import bisect
import json
import math
import os

from .scene import SigmaTracker, ping_point, scene

#: Per-tick columns sent to the page, in this order (SI units, radians);
#: ``head_center``/``head_width`` are null in a replay (the logs do not keep them).
TICK_COLUMNS = ("t", "phase", "mode", "X", "Y", "psi", "r", "depth", "X_hat", "Y_hat",
                "X_com", "Y_com", "psi_com", "v_ls", "v_rs", "v_blr", "v_slr", "v_vert",
                "head_center", "head_width")
#: Columns of a return: time (s), tank-frame point (m), head bearing (rad, body).
PING_COLUMNS = ("t", "x", "y", "bearing")
#: Columns of a fix: detection and application times (s), position (m), eq 27 sigma (m, m, rad).
FIX_COLUMNS = ("t_detect", "t_applied", "X_v", "Y_v", "sigma_x", "sigma_y", "sigma_psi")
#: Columns of a plan of the guidance (tactical_plans.jsonl, view_plan): start time (s),
#: phase, candidate kind, duration (s), planned again, the path's X and Y points (m).
PLAN_COLUMNS = ("t", "phase", "kind", "duration_s", "replan", "path_X", "path_Y")
#: Keys of a phase's eq 27 completion (m, m, rad, weights), as `view.scene.thresholds`.
THRESHOLD_KEYS = ("sigma_x_m", "sigma_y_m", "sigma_psi_rad", "w_e", "w_edot")


class RunModel:
    """The ticks, returns and fixes of one run, in arrival order."""

    def __init__(self, scene_dict: dict):
        self.scene = scene_dict
        self.ticks: list[list] = []
        self._t: list[float] = []
        self.pings: list[list] = []
        self.fixes: list[list] = []
        self.plans: list[list] = []
        #: eq 27 completion of each phase met so far (the mission's own, from the
        #: strategic level's directives); a phase not in it: the defaults, scene["thresholds"]
        self.thresholds: dict[str, dict] = {}
        #: fixes whose detection tick has not come yet (live, the world's and the
        #: execution level's messages arrive on two connections, in either order)
        self._waiting: list[tuple] = []
        self._sigma = SigmaTracker()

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

    def add_plan(self, t: float, phase: str, kind: str, duration_s: float, replan: bool,
                 path_X: list, path_Y: list) -> None:
        """A trajectory the guidance planned at ``t`` (s): its path's points (m)."""
        self.plans.append([t, phase, kind, duration_s, bool(replan),
                           [float(x) for x in path_X], [float(y) for y in path_Y]])

    def set_thresholds(self, phase: str, sigma_x_m: float, sigma_y_m: float, sigma_psi_rad: float,
                       w_e: float, w_edot: float) -> None:
        """The eq 27 completion a phase is judged by (m, m, rad, weights)."""
        self.thresholds[phase] = dict(zip(THRESHOLD_KEYS, map(float, (
            sigma_x_m, sigma_y_m, sigma_psi_rad, w_e, w_edot))))

    def thresholds_of(self, phase: str) -> dict:
        """A phase's eq 27 completion: its own when known, else the defaults."""
        return self.thresholds.get(phase) or self.scene["thresholds"]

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
            th = self.thresholds_of(c["phase"])
            self._sigma.w_e, self._sigma.w_edot = th["w_e"], th["w_edot"]
            # the yaw rate of the tick that applied the fix: the executive's (the fix event's r)
            now = self.tick_at(t_applied)
            r = dict(zip(TICK_COLUMNS, now))["r"] if now is not None else c["r"]
            s = self._sigma.fix(t_detect, X_v, Y_v, c["X_com"], c["Y_com"], c["psi_com"], c["psi"], r)
        self.fixes.append([t_detect, t_applied, X_v, Y_v, *s])

    # -- for the page ----------------------------------------------------------
    #: a cursor before anything was sent
    START = (0, 0, 0, 0, 0)

    def since(self, cursor: tuple) -> tuple[dict, tuple]:
        """What arrived after ``cursor`` (counts of ticks, returns, fixes and plans
        already sent, and of phases whose thresholds were sent; `START` at first)
        and the new cursor. ``thresholds`` is the whole table when it grew."""
        a, b, c, d, e = cursor
        data = {"ticks": self.ticks[a:], "pings": self.pings[b:], "fixes": [_finite(f) for f in self.fixes[c:]],
                "plans": self.plans[d:], "thresholds": dict(self.thresholds) if len(self.thresholds) != e else None}
        return data, (len(self.ticks), len(self.pings), len(self.fixes), len(self.plans), len(self.thresholds))

    def news(self, data: dict) -> bool:
        """True when ``data`` (from `since`) holds anything."""
        return bool(data["ticks"] or data["pings"] or data["fixes"] or data["plans"]
                    or data["thresholds"] is not None)


def _finite(row: list) -> list:
    return [x if not isinstance(x, float) or math.isfinite(x) else None for x in row]


def hello(scene_dict: dict, mode: str, source: str) -> dict:
    """The page's first message: what it shows and how the data is laid out."""
    return {"kind": "hello", "mode": mode, "source": source, "scene": scene_dict,
            "tick_columns": TICK_COLUMNS, "ping_columns": PING_COLUMNS, "fix_columns": FIX_COLUMNS,
            "plan_columns": PLAN_COLUMNS}


# -- replay: a run folder ---------------------------------------------------------
class RunFolderError(ValueError):
    """A folder that is not a run folder (names what is missing)."""


def load_run(run_dir: str) -> RunModel:
    """A finished (or half-written) run folder as a model: ``scenario.json``,
    ``telemetry.csv``, ``sonar.csv``, ``fixes.csv``, ``tactical_plans.jsonl``
    (the guidance's plans) and ``events.jsonl`` (each phase's eq 27
    completion); nothing else is read and nothing is written. A torn last
    line (the writer died) is dropped; a missing log leaves its part empty.

    Raises
    ------
    RunFolderError
        No such folder, or no ``scenario.json`` or ``telemetry.csv`` in it.
    """
    from run.report import read_csv, read_events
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
    for phase, th in phase_thresholds(read_events(os.path.join(run_dir, "events.jsonl"))).items():
        model.set_thresholds(phase, **th)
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
    for r in read_events(os.path.join(run_dir, "tactical_plans.jsonl")):
        model.add_plan(*plan_row(r))
    return model


def plan_row(rec: dict) -> tuple:
    """The `PLAN_COLUMNS` of a ``tactical_plans.jsonl`` record; a record from
    before the path was logged: the straight line from its start to its goal."""
    xs, ys = rec.get("path_X"), rec.get("path_Y")
    if xs is None or ys is None:
        xs, ys = [rec["start"][0], rec["goal"][0]], [rec["start"][1], rec["goal"][1]]
    return (rec["t"], rec.get("phase", ""), rec.get("kind", ""), rec.get("duration_s", 0.0),
            rec.get("replan", False), xs, ys)


def phase_thresholds(events: list[dict]) -> dict:
    """Each phase's eq 27 completion from the strategic level's ``events.jsonl``:
    its ``phase_enter`` record (thresholds ``sigma_o``, weights ``w_e``,
    ``w_edot``), or, in a run logged before ``phase_enter`` carried them, the
    thresholds of its ``phase_exit`` with the default weights."""
    from .scene import thresholds as default_thresholds
    d = default_thresholds()
    out = {}
    for e in events:
        so = e.get("sigma_o")
        if e.get("event") not in ("phase_enter", "phase_exit") or not isinstance(so, dict):
            continue
        if e["event"] == "phase_exit" and e["phase"] in out:
            continue
        out[e["phase"]] = {"sigma_x_m": so["x"], "sigma_y_m": so["y"], "sigma_psi_rad": so["psi"],
                           "w_e": e.get("w_e", d["w_e"]), "w_edot": e.get("w_edot", d["w_edot"])}
    return out
