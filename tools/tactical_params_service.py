"""The tactical service with some `TacticalParams` changed, for regression runs and campaigns.

``python -m tools.tactical_params_service --mode lockstep --param psi_sw_deg=120``

Exactly ``python -m tactical.service`` (same class, same loop, same options),
except that the `TacticalNavigator` gets ``TacticalParams(**changes)`` instead
of the defaults. ``NAME_deg=V`` is accepted for a ``NAME_rad`` field and
converted (``psi_sw_deg=120`` -> ``psi_sw_rad=2.0944``). The level's code is
not changed: `TacticalService` takes a ``params`` argument for this.
"""

from __future__ import annotations

import argparse
import math
import tomllib

from tactical.params import TacticalParams
from tactical.service import DEFAULT_BIND, HEARTBEAT_S, NAV_PERIOD_TICKS, TacticalService


def parse_params(items: list[str]) -> dict:
    """``['psi_sw_deg=120', 'n_min=4']`` -> ``{'psi_sw_rad': 2.094.., 'n_min': 4}``."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SystemExit(f"--param {item!r}: expected NAME=VALUE")
        try:
            val = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            raise SystemExit(f"--param {item!r}: value is not a TOML number or boolean") from None
        if key.endswith("_deg"):
            key, val = key[:-4] + "_rad", math.radians(float(val))
        out[key] = val
    return out


def make_params(changes: dict) -> TacticalParams:
    """`TacticalParams` with ``changes``; an unknown name raises ``SystemExit``."""
    known = set(TacticalParams.__dataclass_fields__)
    bad = sorted(set(changes) - known)
    if bad:
        raise SystemExit(f"unknown TacticalParams field(s): {', '.join(bad)}")
    return TacticalParams(**changes)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bind", default=DEFAULT_BIND)
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--heartbeat-s", type=float, default=HEARTBEAT_S)
    ap.add_argument("--nav-period-ticks", type=int, default=NAV_PERIOD_TICKS)
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a TacticalParams field (NAME_deg for a NAME_rad field)")
    args = ap.parse_args(argv)
    params = make_params(parse_params(args.param))
    ts = TacticalService(mode=args.mode, bind=args.bind, heartbeat_s=args.heartbeat_s,
                         nav_period_ticks=args.nav_period_ticks, params=params)
    ts.svc.install_signal_handlers(interrupt=True)
    ts.svc.announce()
    try:
        ts.svc.run(idle=ts.idle, poll_ms=20)
    finally:
        ts.close()
        ts.svc.close()


if __name__ == "__main__":
    main()
