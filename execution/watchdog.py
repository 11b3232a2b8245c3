"""Watchdog of the execution level: when to cut the thrusters and why.

Checks (each gives a fault string; any fault zeroes every voltage):

- ``sensors``: no ``sensors`` message for ``sensors_timeout_s`` on the wall
  clock. Only the service can see this (the level is driven by sensors), so
  it calls :meth:`Watchdog.check_wall` with the wall time; the fault holds
  until the next sensors message arrives.
- ``nav``: no ``nav`` message for ``nav_timeout_s``. In lockstep the age is
  measured in simulated time: a nav is stamped with the last sensors time
  known when it arrived (the first sensors time if none yet) and its age is
  t_sensors - stamp, so the check is deterministic. In real time the age is
  measured on the wall clock. Clears when a nav arrives.
- ``gyro``: psi or r not finite (that tick), or frozen: psi and r bitwise
  identical to the previous tick's for ``gyro_frozen_ticks`` consecutive
  ticks while the commanded yaw moment was at least
  ``gyro_frozen_min_yaw_Nm`` (a live gyro cannot stand still under a yaw
  command). A frozen gyro latches until a nav with mode 'off' arrives
  (the strategic level's safe state acknowledges it).
- ``depth``: the depth reading is not finite (that tick).
"""

from __future__ import annotations


__all__ = ["Watchdog"]


class Watchdog:
    """State of the checks above.

    Parameters
    ----------
    params : ExecutionParams
    """

    def __init__(self, params):
        self.p = params
        self.realtime = params.clock_mode == "realtime"
        self.nav_stamp = None          # simulated stamp of the last nav
        self.nav_wall = None           # wall time of the last nav
        self.sensors_wall = None       # wall time of the last sensors
        self.wall_fault = ""           # set by check_wall
        self.frozen = False
        self._same = 0
        self._last_gyro = None

    def on_nav(self, t_sensors_last, wall_s, mode):
        """A nav arrived (t_sensors_last: last sensors time or None)."""
        self.nav_stamp = t_sensors_last
        self.nav_wall = wall_s
        if mode == "off":
            self.frozen = False
            self._same = 0

    def on_sensors(self, t, wall_s, psi, r, depth, yaw_moment_prev_Nm):
        """Evaluate the tick's checks.

        A lockstep tick that finds no fault is also made by execution/_law.c
        ``sensors_usual`` (the level's whole usual tick), this method being
        its reference: a change here is a change there
        (tests/test_sensors_usual_compiled.py).

        Parameters
        ----------
        t : float
            Sensors time, s.
        wall_s : float
            Wall time of arrival, s.
        psi, r, depth : float
            Readings (rad, rad/s, m), possibly non-finite.
        yaw_moment_prev_Nm : float
            Yaw moment commanded over the interval that ends now, N m.

        Returns
        -------
        str
            The fault ('' when none); several are joined by '; '.
        """
        self.sensors_wall = wall_s
        self.wall_fault = ""
        p = self.p
        faults = None                  # the usual tick has none: no list made
        if self.nav_stamp is None:
            self.nav_stamp = t         # the nav timer starts at first sensors
        if self.realtime:
            age = wall_s - (self.nav_wall if self.nav_wall is not None
                            else wall_s)
        else:
            age = t - self.nav_stamp
        if age > p.nav_timeout_s:
            faults = [f"nav: none for {age:.2f} s "
                      f"(limit {p.nav_timeout_s:g} s)"]
        if not (psi - psi == 0.0 and r - r == 0.0):     # not both finite
            faults = (faults or []) + ["gyro: psi or r not finite"]
            self._same = 0
            self._last_gyro = None
        else:
            last = self._last_gyro
            if last is not None and psi == last[0] and r == last[1] and \
                    abs(yaw_moment_prev_Nm) >= p.gyro_frozen_min_yaw_Nm:
                self._same += 1
            else:
                self._same = 0
            self._last_gyro = (psi, r)
            if self._same >= p.gyro_frozen_ticks:
                self.frozen = True
        if self.frozen:
            faults = (faults or []) + [f"gyro: frozen (psi, r unchanged for "
                                       f"{p.gyro_frozen_ticks} ticks under a yaw "
                                       f"command)"]
        if not (depth - depth == 0.0):    # not finite
            faults = (faults or []) + ["depth: reading not finite"]
        return "; ".join(faults) if faults else ""

    def check_wall(self, now_s):
        """Wall-clock checks (sensors overdue; nav overdue in real time).

        Parameters
        ----------
        now_s : float
            Wall time, s, on the same clock as the arrivals.

        Returns
        -------
        str
            The wall fault ('' when none); it is also kept in
            :attr:`wall_fault` until the next sensors message.
        """
        faults = []
        if self.sensors_wall is not None:
            age = now_s - self.sensors_wall
            if age > self.p.sensors_timeout_s:
                faults.append(f"sensors: none for {age:.2f} s "
                              f"(limit {self.p.sensors_timeout_s:g} s)")
        if self.realtime and self.nav_wall is not None:
            age = now_s - self.nav_wall
            if age > self.p.nav_timeout_s:
                faults.append(f"nav: none for {age:.2f} s "
                              f"(limit {self.p.nav_timeout_s:g} s)")
        self.wall_fault = "; ".join(faults)
        return self.wall_fault
