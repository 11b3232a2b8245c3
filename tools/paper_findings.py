"""The paper's section 7 findings (a)-(c) as pass/fail criteria over five_pose runs.

One definition of each criterion, read by ``tools/calibrate_lag.py --check``
and by ``tests/test_calibration.py``. Each criterion takes the metrics of
several runs of one configuration (`tools.calibrate_lag.measure`, one dict
per seed) and returns the list of its failures, each naming the run and the
value that missed; an empty list means the finding holds. The findings are
statements about the paper's method, so (a)-(c) are checked on runs in paper
mode (config/paper_mode.toml); `compensated` is what the default method, whose
model has the screws' lag, must give instead.

Metric names (`tools.calibrate_lag.measure`): ``rx5``, ``ry5`` the X and Y
ratios (model / sonar displacement) at the first fix of the pose-5 move,
``dt5`` the interval of that fix since the previous one, s; ``ry_med``,
``ny`` the median Y ratio over the fix intervals of the moves and their
count; ``outcome``, ``contacts``, ``poses_reached``, ``final_error_max_m``.
"""

from __future__ import annotations

import math
import statistics

#: (a) the median over the seeds of the first pose-5 fix's X ratio lies in this band (the paper's
#: "about double", read as 1.6 to 2.9: docs/MODEL.md section 8). One run's ratio is one sample that
#: depends on when the first fix of the move comes, hence the median ...
X_RATIO_RANGE = (1.6, 2.9)
#: ... and every run whose first fix of the move comes within `SHORT_FIX_S` of the previous one has an
#: X ratio of at least this (the model clearly over-predicts) ...
X_RATIO_MIN_EACH = 1.3
#: ... where a later first fix falls when the move is nearly over and reads about 1 whatever the lag, s;
#: at least one run must have a short first fix, or (a) was not read at all.
SHORT_FIX_S = 6.0
#: (b) the Y prediction is right: the median Y ratio over the moves within this of 1 ...
Y_MEDIAN_TOL = 0.1
#: ... over at least this many fix intervals; and, at a short first pose-5 fix, the Y ratio nearer 1
#: than the X ratio (that fix falls in the 30 deg turn from pose 4, where the lagging surge also moves
#: Y, so it is not near 1 itself).
Y_MIN_INTERVALS = 5
#: (c) every pose reached, no contact, and every final error within this in paper mode, m ("positioned
#: to centimetres"; the paper's model holds less tightly than the default one: docs/ESTIMATION.md) ...
PAPER_FINAL_ERROR_MAX_M = 0.12
#: ... and within this with the default method, m.
FINAL_ERROR_MAX_M = 0.10
#: The default method (the lag in its model): the median first pose-5 fix X ratio over the seeds in
#: this band, about 1 (docs/CALIBRATION.md).
COMPENSATED_X_RATIO_RANGE = (0.75, 1.3)
#: Poses of five_pose.
POSES = 5


def _name(m: dict) -> str:
    return str(m.get("run_dir", "?"))


def _median_in(ms: list, key: str, band: tuple[float, float], what: str) -> list[str]:
    vals = [m[key] for m in ms]
    if not vals or not all(math.isfinite(v) for v in vals):
        return [f"{what}: not measured on every run ({', '.join(f'{v:.2f}' for v in vals) or 'no runs'})"]
    med = statistics.median(vals)
    if not band[0] <= med <= band[1]:
        return [f"{what}: median {med:.2f} outside [{band[0]}, {band[1]}] "
                f"(runs: {', '.join(f'{v:.2f}' for v in vals)})"]
    return []


def finding_a(ms: list) -> list[str]:
    """(a) The paper's model over-predicts the surge about twice at the first fix of the pose-5 move."""
    out = _median_in(ms, "rx5", X_RATIO_RANGE, "(a) first pose-5 fix X ratio")
    short = [m for m in ms if m["dt5"] <= SHORT_FIX_S]
    if ms and not short:
        out.append(f"(a) no run has a first pose-5 fix within {SHORT_FIX_S} s "
                   "(intervals " + ", ".join(f"{m['dt5']:.1f}" for m in ms) + " s)")
    for m in short:
        if not m["rx5"] >= X_RATIO_MIN_EACH:
            out.append(f"(a) {_name(m)}: X ratio {m['rx5']:.2f} < {X_RATIO_MIN_EACH} "
                       f"at a fix {m['dt5']:.1f} s after the previous one")
    return out


def finding_b(ms: list) -> list[str]:
    """(b) The Y (sway) prediction is right, over the moves and at that first fix."""
    out = []
    for m in ms:
        if not (m["ny"] >= Y_MIN_INTERVALS and abs(m["ry_med"] - 1.0) <= Y_MEDIAN_TOL):
            out.append(f"(b) {_name(m)}: median Y ratio {m['ry_med']:.2f} over {m['ny']} intervals "
                       f"(wanted within {Y_MEDIAN_TOL} of 1 over at least {Y_MIN_INTERVALS})")
        if m["dt5"] <= SHORT_FIX_S and not abs(m["ry5"] - 1.0) < abs(m["rx5"] - 1.0):
            out.append(f"(b) {_name(m)}: first pose-5 fix Y ratio {m['ry5']:.2f} not nearer 1 "
                       f"than the X ratio {m['rx5']:.2f}")
    return out


def _reached(ms: list, final_error_max_m: float, tag: str) -> list[str]:
    out = []
    for m in ms:
        if m["outcome"] != "success" or m["contacts"] != 0 or m["poses_reached"] != POSES:
            out.append(f"{tag} {_name(m)}: {m['outcome']}, {m['poses_reached']} of {POSES} poses, "
                       f"{m['contacts']} contacts")
        if not m["final_error_max_m"] <= final_error_max_m:
            out.append(f"{tag} {_name(m)}: final error {100 * m['final_error_max_m']:.1f} cm "
                       f"> {100 * final_error_max_m:g} cm")
    return out


def finding_c(ms: list) -> list[str]:
    """(c) Every pose reached to centimetres, nothing touched, the mission a success."""
    return _reached(ms, PAPER_FINAL_ERROR_MAX_M, "(c)")


#: The findings checked on the paper-mode runs, by letter.
FINDINGS = {"a": finding_a, "b": finding_b, "c": finding_c}


def paper_findings(ms: list) -> dict[str, list[str]]:
    """{letter: failures} of (a)-(c) on paper-mode runs; every list empty when the findings hold."""
    if not ms:
        return {k: ["no runs"] for k in FINDINGS}
    return {k: f(ms) for k, f in FINDINGS.items()}


def compensated(ms: list) -> list[str]:
    """The default method: every run a success within `FINAL_ERROR_MAX_M` and no contact, and the
    median first pose-5 fix X ratio about 1 (`COMPENSATED_X_RATIO_RANGE`)."""
    if not ms:
        return ["no runs"]
    return (_reached(ms, FINAL_ERROR_MAX_M, "(default)")
            + _median_in(ms, "rx5", COMPENSATED_X_RATIO_RANGE, "(default) first pose-5 fix X ratio"))
