"""Sonar head manager (Marco & Healey sections 5 and 6).

Modes of the head:

- ``off``: the sonar is not needed (no sweep or hold in force);
- ``init``: the head pings at a fixed bearing (a sector of width 0) until the
  segmentation filter has its initial average ``r_bar`` (Figure 3);
- ``continuous``: clockwise sweep until the cylinder is identified;
- ``sector``: after an identification, a sweep of width psi_sw about the
  eq 21 bearing of the cylinder computed from the execution level's current
  estimate; if no fix comes within ``reacquire_timeout_s`` the target is
  lost and the head returns to ``continuous``.

The manager also tells where a sweep pass ends (the head reversed, jumped,
or the pings stopped for a while), for :meth:`Segmenter.end_pass`.
"""

from __future__ import annotations

import math

from tactical.params import TacticalParams
from tactical.relpos import scan_direction, wrap_pi

MODES = ("off", "init", "continuous", "sector")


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

    __slots__ = ("p", "mode", "center_rad", "tracking", "_track_t", "_last_t", "_last_b",
                 "_dir", "_break")

    def __init__(self, p: TacticalParams) -> None:
        self.p = p
        self.mode = "off"
        self.center_rad = 0.0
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

    # -- per tick ---------------------------------------------------------
    def _set_mode(self, mode: str) -> None:
        if mode != self.mode:
            self.mode = mode
            self._break = True

    def update(self, t_s: float, sonar_on: bool, initialised: bool, X_hat_m: float,
               Y_hat_m: float, psi_rad: float) -> bool:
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
            Execution level's estimate and the gyro heading (eq 21).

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
            self._set_mode("init")
        elif self.tracking:
            psi_sd = scan_direction(X_hat_m, Y_hat_m, psi_rad, p.x_s_m, p.y_s_m)
            if self.mode != "sector":
                self.center_rad = psi_sd
                self._set_mode("sector")
            elif abs(wrap_pi(psi_sd - self.center_rad)) > p.recentre_tol_rad:
                self.center_rad = psi_sd
        else:
            self._set_mode("continuous")
        return lost

    def head_command(self) -> dict:
        """The head command for the mode in force (fields of schema
        ``head_command``; ``end`` is False, the service sets it)."""
        p = self.p
        m = self.mode
        if m == "sector":
            return {"mode": "sector", "center": self.center_rad, "width": p.psi_sw_rad,
                    "step": p.head_step_rad, "end": False}
        if m == "init":
            return {"mode": "sector", "center": p.init_bearing_rad, "width": 0.0,
                    "step": p.head_step_rad, "end": False}
        if m == "continuous":
            return {"mode": "continuous", "center": 0.0, "width": 0.0,
                    "step": p.head_step_rad, "end": False}
        return {"mode": "off", "center": 0.0, "width": 0.0, "step": p.head_step_rad, "end": False}
