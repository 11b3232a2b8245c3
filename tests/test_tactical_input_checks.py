"""The tactical navigator's one-pass field checks agree with the checks field by field.

`TacticalNavigator.on_estimate` and `on_sonar` test the common case (all
fields finite floats, all ping lists plain lists of the same length, every
ping's four numbers with a finite sum) in one pass, and fall back to the
field-by-field checks otherwise. The references here are those checks as
the navigator made them before the one-pass test (written out again, in the
order and with the messages of tactical/navigator.py at 028bbaa); random
messages mixing good values with every kind of bad one (missing, bool, int,
huge int, str, None, NaN, infinities, float sums that overflow, negative
zeros) must give the same values, the same exception and message, and the
same counters.
"""

import math
import random

import pytest

from tactical.errors import TacticalInputError
from tactical.navigator import TacticalNavigator

EST_NUMS = ("t", "X_hat", "Y_hat", "psi", "r", "depth")
EST_OPT = ("u_hat", "v_hat", "fixes")
PING_LISTS = ("ping_t", "ping_bearing", "ping_range", "ping_psi")
_MISSING = object()


def ref_num(msg, key, what):
    if key not in msg:
        raise TacticalInputError(f"{what}: missing field '{key}'")
    v = msg[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TacticalInputError(f"{what}: field '{key}' must be a finite number, got {v!r}")
    return float(v)


def ref_estimate(est):
    """The estimate's fields as the per-field checks take them, or the exception."""
    e = {k: ref_num(est, k, "estimate") for k in EST_NUMS}
    for k in EST_OPT:
        v = est.get(k, 0.0)
        e[k] = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else 0.0
    fault = est.get("fault", "")
    if not isinstance(fault, str):
        raise TacticalInputError(f"estimate: field 'fault' must be a string, got {fault!r}")
    e["fault"] = fault
    return e


def ref_ping_reason(ti, bi, ri, psii, last_t):
    """Why a ping is invalid by the per-field checks (None: valid), or the exception it raises."""
    try:
        ok = math.isfinite(ti) and math.isfinite(bi) and math.isfinite(ri) and math.isfinite(psii)
    except TypeError:
        return "not_a_number"
    if not ok:
        return "not_finite"
    if ri < 0.0:
        return "negative_range"
    if not -math.pi < bi <= math.pi:
        return "bearing_out_of_range"
    if ti < last_t:
        return "time_backwards"
    return None


def outcome(fn, *args):
    try:
        return "ok", fn(*args)
    except Exception as exc:  # noqa: BLE001 - compared, type and message
        return type(exc).__name__, str(exc)


def _bad_value(rng):
    return rng.choice([True, False, None, "1.0", 3, -7, 10 ** 400, math.nan, math.inf, -math.inf,
                       1e308, -1e308, -0.0, 0.0, [1.0], 2.5])


def _estimate_msg(rng):
    est = {"type": "estimate", "seq": 4}
    for k in EST_NUMS + EST_OPT:
        v = rng.uniform(-3.0, 3.0) if k != "fixes" else rng.randint(0, 9)
        r = rng.random()
        if r < 0.12:
            v = _bad_value(rng)
        elif r < 0.15:
            v = _MISSING
        if v is not _MISSING:
            est[k] = v
    r = rng.random()
    if r < 0.8:
        est["fault"] = ""
    elif r < 0.9:
        est["fault"] = rng.choice(["watchdog", 0, None])
    return est


def test_estimate_fields_as_the_per_field_checks():
    rng = random.Random(17)
    seen = set()
    for _ in range(6000):
        est = _estimate_msg(rng)
        nav = TacticalNavigator()
        want = outcome(ref_estimate, est)
        got = outcome(nav.on_estimate, est)
        seen.add(want[0])
        if want[0] == "ok":
            # taken in; what follows may still refuse an absurd value (e.g. the
            # yaw rate 1e308 times a tick), after the fields were stored
            assert got[0] == "ok" or got[0] not in ("TacticalInputError", "OverflowError"), (got, est)
            e = nav._est
            for k, v in want[1].items():
                assert type(e[k]) is type(v) and repr(e[k]) == repr(v), (k, est)
        else:
            assert got == want, est
    assert seen == {"ok", "TacticalInputError", "OverflowError"}


def _ping_value(rng, good):
    """Mostly good; else any bad value but a huge int (which ends the run: see below)."""
    if rng.random() > 0.1:
        return good
    v = _bad_value(rng)
    return 2.5 if isinstance(v, int) and v == 10 ** 400 else v


@pytest.mark.parametrize("seed", [3, 5])
def test_pings_as_the_per_field_checks(seed):
    rng = random.Random(seed)
    nav = TacticalNavigator()
    nav.on_directive({"action": "sweep", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0, "depth_com": 0.4,
                      "wake_at": -1.0})
    last_t = -math.inf
    t = 0.0
    reasons: dict = {}
    valid = 0
    for tick in range(1500):
        t += 0.1
        n = rng.choice([0, 1, 1, 1, 2, 3])
        lists = {k: [] for k in PING_LISTS}
        for j in range(n):
            ti = _ping_value(rng, t - 0.1 + 0.03 * j - (0.5 if rng.random() < 0.03 else 0.0))
            bi = _ping_value(rng, rng.uniform(-3.3, 3.3))
            ri = _ping_value(rng, rng.choice([0.0, rng.uniform(-0.2, 7.0)]))
            pi = _ping_value(rng, rng.uniform(-3.1, 3.1))
            for k, v in zip(PING_LISTS, (ti, bi, ri, pi)):
                lists[k].append(v)
        if rng.random() < 0.02:
            lists[rng.choice(PING_LISTS)].append(1.0)         # lists of unequal length
        if rng.random() < 0.02:
            k = rng.choice(PING_LISTS)
            lists[k] = tuple(lists[k])                        # a tuple is a list here
        msg = {"type": "sonar", "seq": tick, "tick": tick, "t": t, **lists}
        # the reference's verdicts, in order, with the time of the last valid ping
        m = min(len(v) for v in lists.values())
        extra = max(len(v) for v in lists.values()) - m
        if extra:
            reasons["length_mismatch"] = reasons.get("length_mismatch", 0) + extra
        err = None
        for j in range(m):
            try:
                why = ref_ping_reason(*(lists[k][j] for k in PING_LISTS), last_t)
            except Exception as exc:  # noqa: BLE001
                err = (type(exc).__name__, str(exc))
                break
            if why is None:
                valid += 1
                last_t = lists["ping_t"][j]
            else:
                reasons[why] = reasons.get(why, 0) + 1
        got = outcome(nav.on_sonar, msg)
        if err is not None:
            assert got == err
            break
        assert got[0] == "ok", got
        nav.on_estimate({"t": t, "X_hat": 0.0, "Y_hat": 0.0, "u_hat": 0.0, "v_hat": 0.0, "psi": 0.0, "r": 0.0,
                         "depth": 0.4, "fixes": 0, "fault": ""})
        assert nav.counters["invalid_pings"] == reasons
        assert nav.counters["pings"] == valid
    assert {"not_a_number", "not_finite", "negative_range", "bearing_out_of_range",
            "time_backwards"} <= set(reasons)


@pytest.mark.parametrize("bad", [None, "0.5", True, math.nan, math.inf, _MISSING])
def test_sonar_time_checked_with_its_message(bad):
    msg = {"ping_t": [], "ping_bearing": [], "ping_range": [], "ping_psi": []}
    if bad is not _MISSING:
        msg["t"] = bad
    want = outcome(ref_num, msg, "t", "sonar")
    assert want[0] == "TacticalInputError"
    assert outcome(TacticalNavigator().on_sonar, msg) == want


def test_sonar_lists_checked_in_order_with_their_messages():
    base = {"t": 1.0, "ping_t": [], "ping_bearing": [], "ping_range": [], "ping_psi": []}
    for k in PING_LISTS:
        for bad in (None, 1.0, "abc", {"a": 1}):
            msg = dict(base, **{k: bad})
            with pytest.raises(TacticalInputError) as ei:
                TacticalNavigator().on_sonar(msg)
            assert str(ei.value) == f"sonar: field '{k}' must be a list, got {type(bad).__name__}"
    msg = dict(base, ping_range=None, ping_bearing="x")
    with pytest.raises(TacticalInputError, match="'ping_bearing'"):  # the first in order
        TacticalNavigator().on_sonar(msg)
    # an int time is taken as a float (as before)
    assert TacticalNavigator().on_sonar(dict(base, t=2))["t"] == 2.0
    assert type(TacticalNavigator().on_sonar(dict(base, t=2))["t"]) is float


def test_a_ping_too_large_for_a_float_raises_as_before():
    msg = {"t": 1.0, "ping_t": [0.9], "ping_bearing": [0.1], "ping_range": [10 ** 400], "ping_psi": [0.0]}
    nav = TacticalNavigator()
    nav.on_directive({"action": "sweep", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0, "depth_com": 0.4,
                      "wake_at": -1.0})
    want = outcome(ref_ping_reason, 0.9, 0.1, 10 ** 400, 0.0, -math.inf)
    assert want[0] == "OverflowError"
    assert outcome(nav.on_sonar, msg) == want
