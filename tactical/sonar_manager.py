"""Sonar head manager (Marco & Healey sections 5 and 6).

Modes of the head:

- ``off``: the sonar is not needed (no sweep or hold in force);
- ``init``: the head pings at a fixed bearing (a sector of width 0) until the
  segmentation filter has its initial average ``r_bar`` (Figure 3);
- ``continuous``: clockwise sweep until the cylinder is identified;
- ``sector``: after an identification, a sweep about the eq 21 bearing of
  the cylinder computed from the execution level's current estimate; if no
  fix comes within ``reacquire_timeout_s`` the target is lost and the head
  returns to ``continuous``.

Sector tracking (``TacticalParams.sector_tracking``):

- ``"paper"``: width psi_sw, centre from eq 21 with the estimate's position
  and heading as given;
- ``"gyro"`` (default): the caller passes the heading expected at the next
  ping (the newest ping's gyro heading plus the yaw rate times a ping
  period) and the estimate advanced to the tick, so the sector follows the
  cylinder while the vehicle turns; the half-width is the larger of
  psi_sw / 2 and ``asin((u + r_cyl) / D) + sector_edge_pixels * step``, with
  u the position uncertainty since the last fix (passed by the caller) and D
  the predicted distance from the head to the cylinder's centre, up to a
  full sweep when ``u + r_cyl >= D``; after ``research_after_s`` without a
  fix, the sector is a local re-search at least ``research_width_rad`` wide
  about the predicted bearing, until ``reacquire_timeout_s``.

The manager also tells where a sweep pass ends (the head reversed, jumped,
or the pings stopped for a while), for :meth:`Segmenter.end_pass`.
"""

from __future__ import annotations

import math

from tactical import compiled
from tactical.params import TacticalParams
from common.angles import wrap_pi

MODES = ("off", "init", "continuous", "sector")


def new_manager(p: TacticalParams):
    """A sonar manager for ``p``: the compiled twin of `SonarManager`
    (tactical/_tact.c: the same attributes, methods and bits) when it is
    built and not switched off (`tactical.compiled`), else `SonarManager`."""
    if compiled.SonarManager is not None:
        return compiled.SonarManager(p)
    return SonarManager(p)


class SonarManager:
    """Head mode state machine and pass detection.

    Parameters
    ----------
    p : TacticalParams
        Uses psi_sw_rad, head_step_rad, recentre_tol_rad,
        reacquire_timeout_s, pass_gap_rad, pass_gap_s, init_bearing_rad,
        x_s_m, y_s_m.

    Attributes
    ----------
    mode : str
        One of :data:`MODES`.
    center_rad : float
        Sector centre last commanded, body-relative, rad.
    """

    __slots__ = ("p", "mode", "center_rad", "width_rad", "tracking", "_track_t", "_last_t", "_last_b",
                 "_dir", "_break", "predicted_rad", "range_m", "researching")

    def __init__(self, p: TacticalParams) -> None:
        self.p = p
        self.mode = "off"
        self.center_rad = 0.0
        self.width_rad = p.psi_sw_rad
        self.predicted_rad = 0.0     # eq 21 bearing of the last update, body-relative, rad
        self.range_m = 0.0           # predicted head-to-cylinder-centre distance, m
        self.researching = False
        self.tracking = False
        self._track_t = 0.0
        self._last_t: float | None = None
        self._last_b = 0.0
        self._dir = 0
        self._break = False

    # -- per ping ---------------------------------------------------------
    def pass_boundary(self, t_s: float, bearing_rad: float) -> bool:
        """Whether a new sweep pass starts at this ping.

        A pass ends when the mode changed since the last ping, when the ping
        times jump by more than ``pass_gap_s``, when the bearing jumps by
        more than ``pass_gap_rad``, or when the head reverses (the sign of the
        bearing step changes; zero steps, as at a fixed bearing, keep the
        direction).

        Parameters
        ----------
        t_s : float
            Ping time, s.
        bearing_rad : float
            Body-relative bearing, rad.

        Returns
        -------
        bool
        """
        last_t = self._last_t
        self._last_t = t_s
        d = bearing_rad - self._last_b
        if d > math.pi:
            d -= 2.0 * math.pi
        elif d <= -math.pi:
            d += 2.0 * math.pi
        self._last_b = bearing_rad
        brk = self._break
        self._break = False
        if last_t is None:
            self._dir = 0
            return False
        if brk or t_s - last_t > self.p.pass_gap_s or abs(d) > self.p.pass_gap_rad:
            self._dir = 0
            return True
        if d > 1e-9:
            sgn = 1
        elif d < -1e-9:
            sgn = -1
        else:
            return False
        old = self._dir
        self._dir = sgn
        return old != 0 and sgn != old

    def accepts_init_ping(self, bearing_rad: float) -> bool:
        """In ``init`` mode, whether a ping is at the fixed bearing (within
        half a head step); pings taken while the head slews are not used."""
        return abs(wrap_pi(bearing_rad - self.p.init_bearing_rad)) <= 0.5 * self.p.head_step_rad + 1e-9

    # -- per fix ----------------------------------------------------------
    def on_fix(self, t_s: float) -> bool:
        """The cylinder was identified at tick time ``t_s``.

        Returns
        -------
        bool
            True if the manager was not tracking (a first identification or
            a reacquisition).
        """
        was = self.tracking
        self.tracking = True
        self._track_t = t_s
        return not was

    def abandon(self) -> None:
        """Stop tracking without a loss (an identification that was not
        confirmed): the next update goes back to the continuous sweep."""
        self.tracking = False

    # -- per tick ---------------------------------------------------------
    def _set_mode(self, mode: str) -> None:
        if mode != self.mode:
            self.mode = mode
            self._break = True

    def sector_width(self, t_s: float, D_m: float, unc_m: float, confirming: bool = False) -> float:
        """Width of the tracking sector, rad (see the module docstring).

        Parameters
        ----------
        t_s : float
            Tick time, s.
        D_m : float
            Predicted distance from the head to the cylinder's centre, m.
        unc_m : float
            Position uncertainty of the estimate, m.
        confirming : bool
            The sector looks again at an identification held for
            confirmation (``TacticalParams.confirm_detections``): it is only
            as wide as the uncertainty needs, without the ``psi_sw`` floor,
            so that the head is back on the cylinder soon.
        """
        p = self.p
        if p.sector_tracking != "gyro":
            return p.psi_sw_rad
        q = (unc_m + p.r_cyl_m) / D_m if D_m > 0 else 2.0
        half = math.asin(q) + p.sector_edge_pixels * p.head_step_rad if q < 1.0 else math.pi
        if not confirming:
            half = max(half, 0.5 * p.psi_sw_rad)
        self.researching = t_s - self._track_t > p.research_after_s
        if self.researching:
            half = max(half, 0.5 * p.research_width_rad)
        return min(2.0 * math.pi, 2.0 * half)

    def update(self, t_s: float, sonar_on: bool, initialised: bool, X_hat_m: float,
               Y_hat_m: float, psi_rad: float, unc_m: float = 0.0, confirming: bool = False) -> bool:
        """Choose the head mode for the next tick.

        Parameters
        ----------
        t_s : float
            Current tick time, s.
        sonar_on : bool
            The directive in force needs the sonar (sweep or hold).
        initialised : bool
            The segmentation filter has its initial average.
        X_hat_m, Y_hat_m, psi_rad : float
            Execution level's estimate and the gyro heading (eq 21); in
            ``"gyro"`` tracking, as expected at the next ping.
        unc_m : float
            Position uncertainty of the estimate, m (``"gyro"`` tracking).
        confirming : bool
            Tracking an identification held for confirmation (see
            :meth:`sector_width`).

        Returns
        -------
        bool
            True if the target was lost on this tick (sector sweep without
            a fix for ``reacquire_timeout_s``).
        """
        p = self.p
        if not sonar_on:
            if self.mode != "off":
                self._set_mode("off")
            return False
        if self.mode == "off" and self.tracking:
            # Sonar back on: the reacquisition clock restarts now.
            self._track_t = t_s
        lost = False
        if self.tracking and t_s - self._track_t > p.reacquire_timeout_s:
            self.tracking = False
            lost = True
        if not initialised:
            if self.mode != "init":
                self._set_mode("init")
        elif self.tracking:
            # eq 21 (relpos.scan_direction, the same expressions) and the distance
            # from the head to the cylinder's centre, with one cos and sin
            x_s, y_s = p.x_s_m, p.y_s_m
            c, s = math.cos(psi_rad), math.sin(psi_rad)
            hx = X_hat_m + x_s * c - y_s * s
            hy = Y_hat_m + x_s * s + y_s * c
            psi_sd = wrap_pi(math.atan2(-hy, -hx) - psi_rad)
            D = math.hypot(hx, hy)
            self.predicted_rad = psi_sd
            self.range_m = D
            width = self.sector_width(t_s, D, unc_m, confirming)
            if self.mode != "sector":
                self.center_rad = psi_sd
                self.width_rad = width
                self._set_mode("sector")
            elif (abs(wrap_pi(psi_sd - self.center_rad)) > p.recentre_tol_rad
                  or abs(width - self.width_rad) >= p.head_step_rad):
                self.center_rad = psi_sd
                self.width_rad = width
        elif self.mode != "continuous":
            self._set_mode("continuous")
        return lost

    def head_command(self) -> dict:
        """The head command for the mode in force (fields of schema
        ``head_command``; ``end`` is False, the service sets it)."""
        p = self.p
        m = self.mode
        if m == "sector":
            return {"mode": "sector", "center": self.center_rad, "width": self.width_rad,
                    "step": p.head_step_rad, "end": False}
        if m == "init":
            return {"mode": "sector", "center": p.init_bearing_rad, "width": 0.0,
                    "step": p.head_step_rad, "end": False}
        if m == "continuous":
            return {"mode": "continuous", "center": 0.0, "width": 0.0,
                    "step": p.head_step_rad, "end": False}
        return {"mode": "off", "center": 0.0, "width": 0.0, "step": p.head_step_rad, "end": False}
