"""Why a run went off-nominal: the ``why.json`` of a run folder.

`explain` reads what the levels wrote (``events.jsonl``, ``fixes.csv``,
``sonar.csv``, ``telemetry.csv``, ``contacts.csv``) and gives, for every
phase that ended with an off-nominal outcome and for a failure that no phase
explains (a process died, the budget ran out), a small record:

- ``target_lost``: the last fix before the loss (time, X_v, Y_v), the fix
  gap (s) and what the sonar saw from that fix to the loss: pings, returns,
  and the closed segments counted by the Figure 4 reason (`sector_view`,
  the tactical level's segmentation and cylinder test rerun on
  ``sonar.csv``);
- ``timeout`` / ``no_progress`` of a pose or station phase: eq 27's last and
  best sigma against the thresholds, the distance left (truth and from the
  last fix); of a sweep: what the sonar saw during the phase; of a dive: the
  depth reached;
- ``fault``: the detector's words (the fault event's detail) and the
  execution level's fault reading in the telemetry;
- ``contact``: the contact (time, body, obstacle, speed, impulse).

Each record has a one-line ``text``; ``line`` is the record of the run's
cause (the first one otherwise), which the printed summary shows.

A tactical level that explains its losses itself may write
``tactical_losses.jsonl`` (one JSON object a line with at least ``t``, s);
the lines within `LOSS_MATCH_S` of a loss are attached to its record as
``tactical``.
"""

from __future__ import annotations

import math
import os

#: Phase outcomes that are the nominal way on.
NOMINAL = {"reached", "target_found"}
#: A tactical_losses.jsonl line belongs to a loss at most this far in time, s.
LOSS_MATCH_S = 1.0


def sector_view(sonar: list[dict], telemetry: list[dict], t0: float, t1: float) -> dict:
    """What the sonar saw in ``[t0, t1]``: ping counts and segments by Figure 4 reason.

    The segmentation (Figure 3) and the cylinder test (Figure 4) are the
    tactical level's own (default `TacticalParams`), fed the logged pings with
    the true heading at the tick of each ping (the gyro is exact unless the
    scenario gives it noise); pass boundaries as the sonar manager draws them.
    """
    rows = [r for r in sonar if t0 <= r["t"] <= t1]
    out = {"t0": t0, "t1": t1, "pings": len(rows),
           "returns": sum(1 for r in rows if r.get("valid")),
           "last_ping_t": rows[-1]["t"] if rows else None, "segments": {}}
    if not rows:
        return out
    try:
        from tactical.cylinder import classify
        from tactical.params import TacticalParams
        from tactical.segmentation import Segmenter
        from tactical.sonar_manager import SonarManager
        p = TacticalParams()
        seg = Segmenter.from_params(p)
        man = SonarManager(p)
        psi_at = {round(r["t"], 1): r["psi"] for r in telemetry}
        counts: dict = {}

        def count(s):
            if s is not None:
                why = classify(s, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m)
                counts[why] = counts.get(why, 0) + 1

        for r in rows:
            psi = psi_at.get(round(math.floor(r["t"] * 10 + 1e-9) / 10, 1), 0.0)
            if man.pass_boundary(r["t"], r["bearing"]):
                count(seg.end_pass())
            count(seg.add(r["t"], r["bearing"], r["range"], psi))
        count(seg.end_pass())
        out["segments"] = dict(sorted(counts.items()))
    except Exception as exc:  # noqa: BLE001 - an explanation must never sink the summary
        out["segments_error"] = f"{type(exc).__name__}: {exc}"
    return out


def _pings_text(sector: dict) -> str:
    last = f", the last at {sector['last_ping_t']:.1f} s" if sector.get("last_ping_t") is not None else ""
    return f"{sector['pings']} pings ({sector['returns']} returns{last})"


def _phase_rows(telemetry, p):
    return [r for r in telemetry if r["phase"] == p["name"] and p["t_start"] <= r["t"] <= p["t_end"] + 1e-9]


def _fmt_sigma(sig, so) -> str:
    if not sig or not so:
        return "no fix"
    return ", ".join(f"{k} {sig[k]:.3f}/{so[k]:g}" for k in ("x", "y", "psi"))


def _explain_phase(p: dict, events, telemetry, fixes, sonar, losses) -> dict:
    t = p["t_end"]
    item = {"phase": p["name"], "outcome": p["outcome"], "t": t}
    o = p["outcome"]
    before = [f for f in fixes if f["t_detect"] <= t + 1e-9]
    last = before[-1] if before else None
    if o == "target_lost":
        t0 = last["t_detect"] if last else p["t_start"]
        item["last_fix"] = ({"t": last["t_detect"], "X_v": last["X_v"], "Y_v": last["Y_v"]} if last else None)
        item["fix_gap_s"] = round(t - t0, 6) if last else None
        item["sector"] = sector_view(sonar, telemetry, t0, t)
        near = [x for x in losses if abs(float(x.get("t", -1e9)) - t) <= LOSS_MATCH_S]
        if near:
            item["tactical"] = near
        segs = ", ".join(f"{n} {k}" for k, n in item["sector"]["segments"].items()) or "no segment"
        lf = (f"last fix {last['t_detect']:.1f} s at ({last['X_v']:.2f}, {last['Y_v']:.2f}) m, gap {t - t0:.1f} s"
              if last else "no fix before")
        item["text"] = (f"{p['name']}: target lost at {t:.1f} s: {lf}; sonar since: {_pings_text(item['sector'])}, "
                        f"segments: {segs}")
    elif o in ("timeout", "no_progress"):
        eq = p.get("eq27")
        rows = _phase_rows(telemetry, p)
        if eq is not None:
            item["sigma"], item["best_sigma"], item["sigma_o"] = eq.get("sigma"), eq.get("best_sigma"), eq.get("sigma_o")
            item["dwell"] = eq.get("dwell")
            item["distance_left_m"] = p.get("final_error_m")
            item["heading_left_rad"] = p.get("final_error_rad")
            if eq.get("X_v") is not None and rows:
                r = rows[-1]
                item["distance_left_sonar_m"] = math.hypot(r["X_com"] - eq["X_v"], r["Y_com"] - eq["Y_v"])
            dl = item["distance_left_m"]
            item["text"] = (f"{p['name']}: {o} at {t:.1f} s: best sigma {_fmt_sigma(eq.get('best_sigma'), eq.get('sigma_o'))}"
                            f" (last {_fmt_sigma(eq.get('sigma'), eq.get('sigma_o'))}); "
                            + (f"{100 * dl:.1f} cm left (truth)" if dl is not None else "distance left unknown"))
        else:                                # a dive, sweep, surface or wait phase
            item["sector"] = sector_view(sonar, telemetry, p["t_start"], t)
            segs = ", ".join(f"{n} {k}" for k, n in item["sector"]["segments"].items()) or "no segment"
            item["depth_m"] = rows[-1]["depth"] if rows else None
            depth = f" depth {rows[-1]['depth']:.2f} m;" if rows else ""
            item["text"] = (f"{p['name']}: {o} at {t:.1f} s:{depth} sonar {_pings_text(item['sector'])}, "
                            f"segments: {segs}")
    elif o in ("fault", "contact"):
        evs = [e for e in events if e.get("event") in ("fault", "contact") and e.get("phase") == p["name"]
               and abs(float(e.get("t", -1e9)) - t) <= 1.0]
        item["detector"] = [{k: e.get(k) for k in e if k != "event"} | {"event": e.get("event")} for e in evs]
        rows = [r for r in telemetry if r["t"] <= t + 1e-9]
        item["execution_fault"] = rows[-1]["fault"] if rows else ""
        words = "; ".join(str(e.get("detail", "")) for e in evs) or "no detail"
        item["text"] = (f"{p['name']}: {o} at {t:.1f} s: {words}"
                        + (f" (execution level: {item['execution_fault']})" if item["execution_fault"] else ""))
    else:
        item["text"] = f"{p['name']}: {o} at {t:.1f} s"
    return item


def explain(run_dir: str, summary: dict, events: list[dict], telemetry: list[dict],
            fixes: list[dict]) -> dict | None:
    """The why.json record of a run (module docstring); None for a nominal success."""
    from run.report import read_csv, read_events
    sonar = None
    losses = read_events(os.path.join(run_dir, "tactical_losses.jsonl"))     # any JSON-lines file
    items = []
    for p in summary["phases"]:
        if p["outcome"] in NOMINAL:
            continue
        if sonar is None:
            sonar = read_csv(os.path.join(run_dir, "sonar.csv"))
        items.append(_explain_phase(p, events, telemetry, fixes, sonar, losses))
    for c in summary.get("contacts", []):
        from run.report import contact_text
        items.append({"phase": "", "outcome": "contact", "t": c["t"], "contact": c,
                      "text": f"{contact_text(c)}, {c['speed_m_per_s']:.3f} m/s, impulse {c['impulse_N_s']:.2f} N s"
                              + (" (allowed)" if summary.get("contacts_allowed") else "")})
    cause = summary.get("cause", "")
    if summary["outcome"] != "success" and not any(cause.startswith(f"{i['phase']}:") for i in items if i["phase"]) \
            and not cause.startswith("contact:"):
        launcher = [e for e in events if e.get("source") == "launcher" and e.get("event") == "fault"]
        items.append({"phase": "", "outcome": "failure", "t": summary.get("sim_time_s"), "detector": cause,
                      "text": f"{cause} at {summary.get('sim_time_s', 0.0):.1f} s"
                              + (" (the launcher's account)" if launcher else "")})
    if not items and summary["outcome"] == "success":
        return None
    line = next((i["text"] for i in items if i["phase"] and cause.startswith(f"{i['phase']}:{i['outcome']}")), None)
    if line is None and cause.startswith("contact:"):
        line = next((i["text"] for i in items if i["outcome"] == "contact" and not i["phase"]), None)
    if line is None:
        line = next((i["text"] for i in items if i["outcome"] == "failure"), items[0]["text"] if items else cause)
    return {"outcome": summary["outcome"], "cause": cause, "line": line, "items": items}
