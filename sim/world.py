"""The simulated world: plant, tank, sonar, sensors, ticked at the control period.

:class:`World` is the truth that hardware would be (ARCHITECTURE: the world
process stands where the vehicle's hardware would).  sim/service.py wraps it.

Time
----
Tick k covers [t_k, t_k + dt), t_k = k dt (``run.dt_s`` = 0.1 s).  ``step``
holds the clipped voltages and the current over the tick and integrates the
plant (sim/dynamics.py) with ``integrator.substeps`` RK4 steps.  Pings are
made at t_j = j / ping_rate_hz (j = 0, 1, ...) whenever the head is not off.
At the defaults (5 sub-steps of 0.02 s) the 5 and 10 Hz ping times fall on
sub-step boundaries and the pose there is the integrated one; a ping inside a
sub-step (20 Hz) uses the pose (X, Y, psi) linearly interpolated between the
sub-step's ends (error of order h^2 |acceleration| / 8: micrometres).

Contacts
--------
Unless the scenario gives a hull outline (below), the hull is not collided:
the vehicle is its centre of mass (CoM) and its sonar head (at
``h(psi) (x_s, y_s)``, eq 19).  After every RK4 sub-step both
must be at least ``tank.wall_clearance_m`` = g inside every wall, i.e.
``X_min + g <= X, X + hx <= X_max - g`` (hx, hy the head offset in the nav
frame) and likewise in Y.  A sub-step that ends beyond is corrected as an
inelastic bumper: the pose is translated back onto the allowed box (heading
kept), the nav-frame velocity component of the CoM into that wall is zeroed
and, when the head is the point in contact, so is a yaw rate that would swing
the head further into the wall.  Thrust, shaft states and the current are left
alone (a screw can keep pushing against the wall).

The cylinder (radius r_cyl at the nav origin) is a second inelastic bumper:
neither the CoM nor the head may come closer than r_cyl to its centre.  A
sub-step that ends inside is corrected the same way: the pose is translated
radially (heading kept) so the point inside lies on the circle, the CoM's
nav-frame velocity towards the centre is zeroed, and so is a yaw rate that
swings a touching head further in.

A hull outline (``hull.outline_m``, a polygon in the body frame; sim/hull.py)
is a third body, checked after the CoM and the head: its vertices must stay
inside the walls themselves (the outline is the skin: no clearance), and its
boundary outside the cylinder.  A sub-step that ends with the outline beyond
a wall translates the pose back by the deepest vertex's depth; one that ends
with the outline in the cylinder translates it along the normal through the
nearest boundary point (a vertex, or the foot of the perpendicular on an
edge) until that point is on the circle.  Velocities are zeroed as for the
head (the CoM's component into the obstacle, a yaw rate swinging the
touching point further in).  Without an outline none of this runs, and a run
is bit-for-bit that of the two bodies alone (centre of mass and head).

Every onset of a contact of a body (``com``, ``head`` or ``hull``) with an obstacle
(``north_wall``, ``south_wall``, ``east_wall``, ``west_wall``, ``cylinder``) -
a sub-step that needed a correction for that pair after one that did not - is
recorded as a :class:`Contact`: the time of the sub-step's end (s), the body,
the obstacle, the speed of the touching point towards the obstacle just before
the correction (m/s) and the impulse the bumper gave, the magnitude of
(M_x du, M_y dv) with M_x = m + m_ax, M_y = m + m_ay (N s).
``World.contacts`` counts onsets of being in contact at all (a corrected
sub-step after an uncorrected one), ``World.contact_log`` lists every
recorded onset and :meth:`World.take_contacts` hands the new ones over once;
``World.in_contact`` says whether the last sub-step was corrected.  A ``hull``
contact also carries the touching feature (``"vertex i"`` or ``"edge i-j"``,
indices into the outline) and the point in the body frame.  Cost: four
comparisons and a squared distance per sub-step while the CoM is farther than
``hypot(x_s, y_s) + g`` from every wall and than ``r_cyl + hypot(x_s, y_s)``
from the cylinder's centre, so a run that stays clear of them is bit-for-bit
the unconstrained integration (with a hull, the outline's largest vertex
distance takes the place of ``hypot(x_s, y_s)`` when it is larger).

Times
-----
The simulated times the world reports (``t_s``, the pings' times, the
contacts') are computed from integer counts (ticks, pings, sub-steps) and
rounded to the decimals of their period (`decimals_of`), so that they are the
exact decimals the counts stand for (``12.1``, not ``12.100000000000001``).

Randomness
----------
One ``numpy.random.default_rng(seed)``; its four spawned children feed the
sonar noise, the gyro at ping times, the tick sensors and the current, so
that e.g. calling :meth:`World.sensors` more or less often does not change
the sonar's noise.  Same seed, same calls: identical outputs.
"""

from __future__ import annotations

import math
import struct

import numpy as np

from sim import dynamics
from sim.current import CurrentModel
from sim.dynamics import plant_constants, rk4_plant_step
from sim.hull import cylinder_hit, outline_radius, wall_hits
from sim.scenario import Scenario
from sim.sensors import Sensors, wrap_pi
from sim.sonar import SonarHead, SonarNoise, beam_range, ray_offsets
from sim.thrusters import lag_coefficients

__all__ = ["World", "WorldEnded", "Contact", "OBSTACLES", "BODIES", "decimals_of"]

#: Time tolerance when comparing ping times with sub-step ends, s.
_T_EPS = 1e-9
#: The voltages of `World.step`, in order (the names its errors give).
_VOLTAGE_NAMES = ("v_ls", "v_rs", "v_blr", "v_slr", "v_vert")
#: No (body, obstacle) pair touching.
_NO_PAIRS: frozenset = frozenset()
#: What can touch (module docstring, "Contacts").
BODIES = ("com", "head", "hull")
#: What can be touched.
OBSTACLES = ("north_wall", "south_wall", "east_wall", "west_wall", "cylinder")
#: Most decimals a reported time is rounded to (a period with no short decimal form).
_MAX_DECIMALS = 9
#: sonar.fail_mode and sensors.gyro_fail_mode as the compiled tick's codes (sim/_world.c FAIL_*, GYRO_*).
_SONAR_FAIL_CODES = {"none": 0, "silent": 1, "no_return": 2, "garbage": 3}
_GYRO_FAIL_CODES = {"none": 0, "frozen": 1, "nan": 2}
#: The body-obstacle pairs of the compiled tick's contact bits (sim/_world.c):
#: bit ``5 body + obstacle``, bodies and obstacles each in sorted order, so that
#: increasing bits are sorted pairs (the order `World._contact` records onsets in).
_PAIR_OF_BIT = tuple((body, obstacle) for body in ("com", "head") for obstacle in sorted(OBSTACLES))

# The compiled world (sim/_world.c ``Core``, built by ``make setup``): the
# state, the ticks, the pings, the sensors and the truth of a world without a
# hull outline, the same bits as the Python code here (`World._step_python`,
# `_ping`, `sensors`, `truth`; tests/test_sim_tick_compiled.py); not used
# with PHOENIX_SIM_COMPILED=0 (`sim.dynamics.COMPILED_ENV`), with
# ``World(..., compiled=False)``, nor when not built.
try:
    from sim import _world as _cworld
except ImportError:
    _cworld = None
#: Whether worlds without a hull outline tick in compiled code (sim/_world.c).
COMPILED = _cworld is not None and dynamics.COMPILED


def decimals_of(period_s: float) -> int:
    """Fewest decimals (at most 9) that write ``period_s`` exactly as its shortest repr does.

    0.1 -> 1, 0.02 -> 2, 0.05 -> 2, 1.0 -> 0; a period such as 1/3 -> 9.
    """
    for d in range(_MAX_DECIMALS + 1):
        if round(period_s, d) == period_s:
            return d
    return _MAX_DECIMALS


class Contact(tuple):
    """One contact onset: (t_s, body, obstacle, speed_m_per_s, impulse_N_s, X_m, Y_m[, feature, x_b_m, y_b_m]).

    ``X_m, Y_m``: the centre of mass after the correction (nav frame).  A
    ``hull`` contact has three more entries: the touching ``feature`` of the
    outline (``"vertex i"`` or ``"edge i-j"``) and the touching point
    ``(x_b_m, y_b_m)`` in the body frame (m); ``com`` and ``head`` contacts
    have seven entries and these read None.
    """

    __slots__ = ()

    def __new__(cls, t_s, body, obstacle, speed_m_per_s, impulse_N_s, X_m, Y_m, feature=None, x_b_m=None,
                y_b_m=None):
        if feature is None:
            return tuple.__new__(cls, (t_s, body, obstacle, speed_m_per_s, impulse_N_s, X_m, Y_m))
        return tuple.__new__(cls, (t_s, body, obstacle, speed_m_per_s, impulse_N_s, X_m, Y_m, feature, x_b_m, y_b_m))

    t_s = property(lambda self: self[0])
    body = property(lambda self: self[1])
    obstacle = property(lambda self: self[2])
    speed_m_per_s = property(lambda self: self[3])
    impulse_N_s = property(lambda self: self[4])
    X_m = property(lambda self: self[5])
    Y_m = property(lambda self: self[6])
    feature = property(lambda self: self[7] if len(self) > 7 else None)
    x_b_m = property(lambda self: self[8] if len(self) > 7 else None)
    y_b_m = property(lambda self: self[9] if len(self) > 7 else None)

    def as_dict(self) -> dict:
        d = {"t": self[0], "body": self[1], "obstacle": self[2], "speed_m_per_s": self[3],
             "impulse_N_s": self[4], "X": self[5], "Y": self[6]}
        if len(self) > 7:
            d.update({"feature": self[7], "x_b_m": self[8], "y_b_m": self[9]})
        return d


class WorldEnded(RuntimeError):
    """step() was called at or after run.max_sim_time_s."""


class World:
    """The simulated tank, vehicle and sensors.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario (:func:`sim.scenario.load_scenario`).
    seed : int
        Seed of the one random generator.
    compiled : bool or None
        Tick in compiled code (sim/_world.c) when the world has no hull
        outline: None (default) when it is built and not switched off
        (`COMPILED`), False for the Python reference.
    """

    def __init__(self, scenario: Scenario, seed: int, compiled: bool | None = None):
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a sim.scenario.Scenario, got {type(scenario).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.scenario = scenario
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        rng_sonar, rng_ping_gyro, rng_sensors, rng_current = rng.spawn(4)
        sc = scenario
        self.dt_s: float = sc.run.dt_s
        self._core = None
        self.max_sim_time_s = sc.run.max_sim_time_s
        self._n_sub = sc.integrator.substeps
        self._h = self.dt_s / self._n_sub
        self._vmax = sc.plant.v_max_V
        self._lag = lag_coefficients(sc.thrusters)
        self._k = plant_constants(sc.plant, self._lag)
        self._ideal = tuple(a == 0.0 for a in self._lag)
        #: the shafts that follow their voltage at once (lag off), by index
        self._ideal_idx = tuple(i for i, ideal in enumerate(self._ideal) if ideal)
        st = sc.start
        self._state: tuple = (st.u_m_s, st.v_m_s, st.r_rad_s, st.X_m, st.Y_m, st.psi_rad,
                          st.w_m_s, st.depth_m, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._tick = 0
        self._t_dec = decimals_of(self.dt_s)
        self._t_now = round(0 * self.dt_s, self._t_dec)   # t_s, set by step
        self._bounds = sc.tank.bounds
        g = sc.tank.wall_clearance_m
        x0, x1, y0, y1 = self._bounds
        self._box = (x0 + g, x1 - g, y0 + g, y1 - g)      # allowed region of CoM and head
        rh = math.hypot(sc.sonar.x_s_m, sc.sonar.y_s_m)
        self._free = (x0 + g + rh, x1 - g - rh, y0 + g + rh, y1 - g - rh)  # CoM here: no contact possible
        self._contacts = 0
        self._in_contact = False
        self._touch_pairs: frozenset = _NO_PAIRS    # (body, obstacle) pairs of the last sub-step
        self.contact_log: list[Contact] = []
        self._contact_new = 0                       # contact_log[_contact_new:] not taken yet
        self._r_cyl = sc.tank.cylinder_radius_m
        self._cyl_near2 = (sc.tank.cylinder_radius_m + rh) ** 2   # CoM farther: no cylinder contact
        self._hull = sc.hull.outline_m                # () : no hull
        if self._hull:
            self._hull_box = (x0, x1, y0, y1)         # the outline may reach the walls themselves
            rH = outline_radius(self._hull)
            f0, f1, f2, f3 = self._free
            self._free = (max(f0, x0 + rH), min(f1, x1 - rH), max(f2, y0 + rH), min(f3, y1 - rH))
            self._cyl_near2 = max(self._cyl_near2, (sc.tank.cylinder_radius_m + rH) ** 2)
        self._Mx = sc.plant.M_x_kg
        self._My = sc.plant.M_y_kg
        self._h_dec = decimals_of(self.dt_s / sc.integrator.substeps)
        self._bottom = sc.tank.depth_m
        so = sc.sonar
        self._xs, self._ys = so.x_s_m, so.y_s_m
        self._offsets = ray_offsets(so.beam_width_rad, so.n_rays)
        self._max_range = so.max_range_m
        self._ping_period = 1.0 / so.ping_rate_hz
        self._ping_dec = decimals_of(self._ping_period)
        self._ping_j = 0
        self._fail_mode = so.fail_mode
        self._fail_at = so.fail_at_s
        self._head = SonarHead(so.min_step_rad, so.initial_bearing_rad)
        self._noise = SonarNoise(so, rng_sonar)
        self._ping_gyro = Sensors(sc.sensors, rng_ping_gyro)
        self._gyro_fail_mode = sc.sensors.gyro_fail_mode
        self._gyro_fail_at = sc.sensors.gyro_fail_at_s
        self._gyro_last = (0.0, 0.0)        # last good (psi, r), for the 'frozen' failure
        self._sensors = Sensors(sc.sensors, rng_sensors)
        self._sensor_cache: tuple[int, dict] | None = None
        self._current = CurrentModel(sc.current, self.dt_s, rng_current)
        self._applied: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
        #: the compiled tick's constants (sim/_world.c), None: the Python tick
        use_c = COMPILED if compiled is None else (compiled and COMPILED)
        self._tick_cfg = self._core_config() if use_c else None
        #: the compiled world's state and ticks (sim/_world.c ``Core``), None: the Python tick. It holds
        #: what the attributes above hold on the Python path from here on (`_y`, the tick, the pings'
        #: count, the contact flags, the head's position, the last gyro reading, the sensors' cache)
        #: and draws from the same streams (the chains of sim.draws).
        self._core = None if self._tick_cfg is None else _cworld.Core(
            self._tick_cfg, self._state, self._offsets, self._noise.uniform_chain, self._noise.normal_chain,
            self._ping_gyro.chain, self._sensors.chain, self._current, self._head)
        self.max_sim_time_s = self._max_t           # the compiled step's copy of the bound

    def _core_config(self) -> bytes | None:
        """The constants of the compiled tick, packed in sim/_world.c's layout;
        None when the Python tick must run (a hull outline, a state that is not floats)."""
        if self._hull or not all(type(x) is float for x in self._state):
            return None
        sc = self.scenario
        so, se = sc.sonar, sc.sensors
        ideal = sum(1 << i for i in self._ideal_idx)
        cfg = (*self._k, self._h, float(self._n_sub), self.dt_s, self._bottom, *self._free, self._cyl_near2,
               *self._box, self._xs, self._ys, self._r_cyl, _T_EPS, self._ping_period, float(ideal),
               self._vmax,
               *self._bounds, so.max_range_m, so.dropout_prob, so.false_range_prob, so.range_noise_m,
               float(_SONAR_FAIL_CODES[so.fail_mode]), so.fail_at_s, self._head.q, float(self._head.n_steps),
               float(_GYRO_FAIL_CODES[se.gyro_fail_mode]), se.gyro_fail_at_s,
               se.gyro_psi_bias_rad, se.gyro_psi_noise_rad, se.gyro_r_bias_rad_s, se.gyro_r_noise_rad_s,
               se.depth_bias_m, se.depth_noise_m, float(self._t_dec), float(self._ping_dec),
               1.0 if self._current.moves else 0.0)
        if len(cfg) != _cworld.CONFIG_DOUBLES:
            raise RuntimeError(f"sim/_world.so expects {_cworld.CONFIG_DOUBLES} constants, sim.world packs "
                               f"{len(cfg)}: rebuild it (make lib)")
        return struct.pack(f"{len(cfg)}d", *cfg)

    # ------------------------------------------------------------ queries
    @property
    def t_s(self) -> float:
        """Current simulated time t_k = k dt, s (rounded to dt's decimals: "Times")."""
        return self._t_now if self._core is None else self._core.t_now

    @property
    def tick(self) -> int:
        """Ticks done so far."""
        return self._tick if self._core is None else self._core.tick

    @property
    def max_sim_time_s(self) -> float:
        """The simulated time at which the run ends, s (run.max_sim_time_s unless set)."""
        return self._max_t

    @max_sim_time_s.setter
    def max_sim_time_s(self, t_s: float) -> None:
        self._max_t = t_s
        if self._core is not None:              # the compiled step's copy of `ended`'s bound
            try:
                stop = float(t_s - _T_EPS)
            except (TypeError, ValueError, OverflowError):
                stop = math.nan                 # `step` then always asks `ended`, which raises what it raises
            self._core.t_stop = stop

    @property
    def ended(self) -> bool:
        """True once t_s has reached run.max_sim_time_s."""
        return self.t_s >= self.max_sim_time_s - _T_EPS

    @property
    def applied_voltages(self) -> tuple[float, float, float, float, float]:
        """The clipped voltages (v_ls, v_rs, v_blr, v_slr, v_vert) last applied, V."""
        return self._applied if self._core is None else self._core.applied

    @property
    def _y(self) -> tuple:
        """The state, sim.dynamics' 13 floats (u, v, r, X, Y, psi, w, depth, the five shafts)."""
        return self._state if self._core is None else self._core.y

    @_y.setter
    def _y(self, y: tuple) -> None:
        if self._core is None:
            self._state = y
        else:
            self._core.y = y

    @property
    def _touching(self) -> frozenset:
        """The (body, obstacle) pairs in contact after the last sub-step."""
        if self._core is None:
            return self._touch_pairs
        bits = self._core.touching
        return frozenset(p for i, p in enumerate(_PAIR_OF_BIT) if bits >> i & 1)

    @property
    def head(self) -> SonarHead:
        """The sonar head (sim/sonar.py), its position and sweep up to date."""
        if self._core is not None:
            self._core.store_head(self._head)
        return self._head

    @property
    def shaft_states(self) -> tuple[float, float, float, float, float]:
        """Thruster shaft states Omega (ls, rs, blr, slr, vert), V (sim/thrusters.py)."""
        return tuple(self._y[8:13])

    @property
    def contacts(self) -> int:
        """Number of contact onsets so far (see "Contacts" in the module docstring)."""
        return self._contacts if self._core is None else self._core.contacts

    @property
    def in_contact(self) -> bool:
        """True if the last sub-step ended in contact with a wall or the cylinder (pose projected back)."""
        return self._in_contact if self._core is None else self._core.in_contact

    def take_contacts(self) -> list[Contact]:
        """The contact onsets recorded since the last call (each handed over once)."""
        new = self.contact_log[self._contact_new:]
        self._contact_new = len(self.contact_log)
        return new

    def sensors(self) -> dict:
        """Gyro heading psi (rad), yaw rate r (rad/s) and depth (m, down) at t_s.

        The measurement is made once per tick; repeated calls in the same tick
        return the same values.
        """
        if self._core is not None:
            return self._core.sensors()
        cache = self._sensor_cache
        if cache is not None and cache[0] == self._tick:
            return dict(cache[1])
        y = self._state
        sen = self._sensors
        psi = sen.heading(y[5])
        r = sen.yaw_rate(y[2])
        depth = sen.depth(y[7])
        if self._gyro_fail_mode == "none":  # the usual case of _gyro_failure
            self._gyro_last = (psi, r)
        else:
            psi, r = self._gyro_failure(psi, r)
        m = {"psi": psi, "r": r, "depth": depth}
        self._sensor_cache = (self._tick, m)
        return dict(m)

    def _gyro_failure(self, psi: float, r: float) -> tuple[float, float]:
        """Apply sensors.gyro_fail_mode from sensors.gyro_fail_at_s on (tick and ping readings)."""
        if self._gyro_fail_mode == "none" or self._t_now < self._gyro_fail_at - _T_EPS:
            self._gyro_last = (psi, r)
            return psi, r
        if self._gyro_fail_mode == "nan":
            return math.nan, math.nan
        return self._gyro_last                              # frozen

    def truth(self) -> dict:
        """True state at t_s, nav frame (origin at the cylinder centre).

        Returns
        -------
        dict
            t (s), X, Y (m), psi (rad, wrapped to (-pi, pi]), u, v (m/s),
            r (rad/s), depth (m, down), u_c, v_c (m/s: the current's
            body-fixed components, eq 5).
        """
        if self._core is not None:
            return self._core.truth()
        u, v, r, X, Y, psi, _w, d = self._state[:8]
        cX, cY = self._current.value
        c, s = math.cos(psi), math.sin(psi)
        return {"t": self._t_now, "X": X, "Y": Y, "psi": wrap_pi(psi), "u": u, "v": v, "r": r, "depth": d,
                "u_c": c * cX + s * cY, "v_c": -s * cX + c * cY}

    # ------------------------------------------------------------ commands
    def set_head(self, mode: str, center_rad: float, width_rad: float, step_rad: float) -> None:
        """Command the sonar head (sim/sonar.py: 'off', 'continuous', 'sector').

        Raises
        ------
        ValueError
            Bad mode, or a step that is not a positive multiple of 0.9 deg.
        """
        core = self._core
        if core is None:
            self._head.set(mode, center_rad, width_rad, step_rad)
        elif not core.same_head(mode, center_rad, width_rad, step_rad):   # the usual case returns here
            head = self.head                    # its position from the compiled tick
            head.set(mode, center_rad, width_rad, step_rad)
            core.load_head(head)

    def step(self, voltages) -> list[tuple[float, float, float, float]]:
        """Apply voltages over [t, t + dt) and advance the world one tick.

        Parameters
        ----------
        voltages : sequence of 5 floats
            (v_ls, v_rs, v_blr, v_slr, v_vert), V; clipped at +-v_max.

        Returns
        -------
        list of tuple
            The pings made during [t, t + dt): (t_ping_s, bearing_rad in
            (-pi, pi] body-relative, range_m (0 = no return), psi_meas_rad).

        Raises
        ------
        ValueError
            Not five finite numbers.
        WorldEnded
            t_s has reached run.max_sim_time_s.
        """
        core = self._core
        if core is not None:
            out = core.step(voltages)
            if out.__class__ is list:           # the usual case
                return out
            if out.__class__ is tuple:          # rare: a contact began in this tick
                self._record_onsets(out[1])
                return out[0]
            # None: ended, or not five finite floats: checked here, then converted or refused
            if self.ended:
                raise WorldEnded(f"simulated time {self.t_s:.3f} s reached run.max_sim_time_s={self.max_sim_time_s}")
            out = core.step(self._clipped(voltages), False)    # the end is checked
            if out.__class__ is tuple:
                self._record_onsets(out[1])
                return out[0]
            return out
        if self.ended:
            raise WorldEnded(f"simulated time {self.t_s:.3f} s reached run.max_sim_time_s={self.max_sim_time_s}")
        return self._step_python(self._clipped(voltages))

    def _clipped(self, voltages) -> tuple[float, float, float, float, float]:
        """The five voltages as floats clipped at +-v_max, V; ValueError naming a bad one."""
        try:
            vs = tuple(voltages)
        except TypeError:
            raise ValueError("voltages must be a sequence of 5 numbers (v_ls, v_rs, v_blr, v_slr, v_vert)") from None
        if len(vs) != 5:
            raise ValueError(f"voltages must have 5 entries (v_ls, v_rs, v_blr, v_slr, v_vert), got {len(vs)}")
        vmax = self._vmax
        clipped = []
        isfinite = math.isfinite
        for name, x in zip(_VOLTAGE_NAMES, vs):
            if type(x) is not float:            # a float is the usual case: no conversion
                if isinstance(x, bool) or not isinstance(x, (int, float)):
                    raise ValueError(f"{name} must be a finite number, got {x!r}")
                x = float(x)
            if not isfinite(x):
                raise ValueError(f"{name} must be a finite number, got {x!r}")
            clipped.append(vmax if x > vmax else (-vmax if x < -vmax else x))
        return tuple(clipped)

    def _record_onsets(self, records) -> None:
        """The compiled tick's contact onsets into `contact_log`, as `_contact` records them:
        per sub-step (sub_k, du, dv, X, Y, ((pair bit, speed), ...)), the pairs sorted."""
        for sub_k, du, dv, X, Y, pairs in records:
            impulse = math.hypot(self._Mx * du, self._My * dv)
            t = round(sub_k * self._h, self._h_dec)
            for bit, speed in pairs:
                body, obstacle = _PAIR_OF_BIT[bit]
                self.contact_log.append(Contact(t, body, obstacle, speed, impulse, X, Y))

    def _step_python(self, clipped: tuple) -> list:
        """`step` after the voltages' check, in Python: the reference of the
        compiled tick (sim/_world.c), and the tick of a world with a hull outline."""
        self._applied = clipped
        y = self._state
        if self._ideal_idx:                     # lag off: Omega = V at once
            y = list(y)
            for i in self._ideal_idx:
                y[8 + i] = clipped[i]
            y = tuple(y)
        cX, cY = self._current.value
        cmd = (clipped[0] * abs(clipped[0]), clipped[1] * abs(clipped[1]), clipped[2] * abs(clipped[2]),
               clipped[3] * abs(clipped[3]), clipped[4] * abs(clipped[4]), cX, cY)
        h = self._h
        t0 = self._tick * self.dt_s
        t_end = t0 + self.dt_s - _T_EPS
        pings: list = []
        k = self._k
        bottom = self._bottom
        t_ping = self._ping_j * self._ping_period
        fx0, fx1, fy0, fy1 = self._free
        near2 = self._cyl_near2
        eps = _T_EPS
        for i in range(self._n_sub):
            ti = t0 + i * h
            y1 = rk4_plant_step(y, h, k, cmd)
            d = y1[7]
            if d < 0.0 or d > bottom:  # surface and bottom: the vehicle stops there
                lst = list(y1)
                lst[7] = 0.0 if d < 0.0 else bottom
                lst[6] = max(lst[6], 0.0) if d < 0.0 else min(lst[6], 0.0)
                y1 = tuple(lst)
            X, Y = y1[3], y1[4]
            if X < fx0 or X > fx1 or Y < fy0 or Y > fy1 or X * X + Y * Y < near2:
                y1, touching = self._contact(y1, self._tick * self._n_sub + i + 1)
                hit = bool(touching)
                if hit and not self._in_contact:
                    self._contacts += 1
                self._in_contact = hit
                self._touch_pairs = touching
            elif self._in_contact or self._touch_pairs:   # the usual case: nothing to clear
                self._in_contact = False
                self._touch_pairs = _NO_PAIRS
            t_next = ti + h - eps
            while t_ping < t_next and t_ping < t_end:
                frac = (t_ping - ti) / h
                if frac <= 1e-9:
                    X, Y, psi = y[3], y[4], y[5]
                else:
                    X = y[3] + frac * (y1[3] - y[3])
                    Y = y[4] + frac * (y1[4] - y[4])
                    psi = y[5] + frac * (y1[5] - y[5])
                p = self._ping(round(t_ping, self._ping_dec), X, Y, psi)
                if p is not None:
                    pings.append(p)
                self._ping_j += 1
                t_ping = self._ping_j * self._ping_period
            y = y1
        self._state = y
        self._tick += 1
        self._t_now = round(self._tick * self.dt_s, self._t_dec)
        self._current.advance()
        return pings

    def _contact(self, y1: tuple, sub_k: int) -> tuple[tuple, frozenset]:
        """Walls, then the cylinder (inelastic bumpers); record onsets; return (state, touching pairs).

        ``sub_k``: the count of sub-steps done at the end of this one (its time is sub_k h).
        """
        y, walls = self._wall_contact(y1)
        y, cyl = self._cylinder_contact(y)
        if self._hull:
            y, hull = self._hull_contact(y)
            cyl = cyl + hull
        if not walls and not cyl:
            return y, frozenset()
        pairs = {}
        for hit in walls + cyl:
            pairs.setdefault((hit[0], hit[1]), hit[2:])
        touching = frozenset(pairs)
        new = [p for p in pairs if p not in self._touch_pairs]
        if new:
            du = y[0] - y1[0]
            dv = y[1] - y1[1]
            impulse = math.hypot(self._Mx * du, self._My * dv)
            t = round(sub_k * self._h, self._h_dec)
            for body, obstacle in sorted(new):
                speed, *where = pairs[(body, obstacle)]     # where: (feature, x_b, y_b) for the hull
                self.contact_log.append(Contact(t, body, obstacle, speed, impulse, y[3], y[4], *where))
        return y, touching

    def _hull_contact(self, y: tuple) -> tuple[tuple, list]:
        """Keep the hull outline inside the walls and outside the cylinder (inelastic bumper).

        Returns (state, [('hull', obstacle, speed into it before the correction (m/s), feature, x_b, y_b)]).
        """
        u, v, r, X, Y, psi = y[:6]
        c, s = math.cos(psi), math.sin(psi)
        Xd = c * u - s * v                          # CoM velocity, nav frame
        Yd = s * u + c * v
        hits = []
        for obstacle, depth, i, (ox, oy) in wall_hits(X, Y, psi, self._hull, self._hull_box):
            bx, by = self._hull[i]
            # the vertex's velocity (nav): the CoM's plus yaw's, d(ox)/dt = -r oy, d(oy)/dt = r ox
            if obstacle == "west_wall":
                hits.append(("hull", obstacle, max(0.0, -(Xd - r * oy)), f"vertex {i}", bx, by))
                X += depth
                Xd = max(Xd, 0.0)
                if -r * oy < 0.0:                   # yaw swings the vertex further in
                    r = 0.0
            elif obstacle == "east_wall":
                hits.append(("hull", obstacle, max(0.0, Xd - r * oy), f"vertex {i}", bx, by))
                X -= depth
                Xd = min(Xd, 0.0)
                if -r * oy > 0.0:
                    r = 0.0
            elif obstacle == "south_wall":
                hits.append(("hull", obstacle, max(0.0, -(Yd + r * ox)), f"vertex {i}", bx, by))
                Y += depth
                Yd = max(Yd, 0.0)
                if r * ox < 0.0:
                    r = 0.0
            else:
                hits.append(("hull", obstacle, max(0.0, Yd + r * ox), f"vertex {i}", bx, by))
                Y -= depth
                Yd = min(Yd, 0.0)
                if r * ox > 0.0:
                    r = 0.0
        hit = cylinder_hit(X, Y, psi, self._hull, self._r_cyl)
        if hit is not None:
            push, (nx, ny), feature, (bx, by), (ox, oy) = hit
            pvx = Xd - r * oy                       # the touching point's velocity, nav frame
            pvy = Yd + r * ox
            hits.append(("hull", "cylinder", max(0.0, -(pvx * nx + pvy * ny)), feature, bx, by))
            X += push * nx                          # onto the circle, heading kept
            Y += push * ny
            vn = Xd * nx + Yd * ny
            if vn < 0.0:                            # CoM moving towards the cylinder: stopped
                Xd -= vn * nx
                Yd -= vn * ny
            if (-r * oy * nx + r * ox * ny) < 0.0:  # yaw swings the point in
                r = 0.0
        if not hits:
            return y, []
        out = list(y)
        out[0] = c * Xd + s * Yd                    # back to body rates, h(psi)^T
        out[1] = -s * Xd + c * Yd
        out[2], out[3], out[4] = r, X, Y
        return tuple(out), hits

    def _wall_contact(self, y: tuple) -> tuple[tuple, list]:
        """Project the state back inside the walls (inelastic bumper).

        Returns (state, [(body, obstacle, speed into it before the correction, m/s), ...]).
        """
        u, v, r, X, Y, psi = y[:6]
        c, s = math.cos(psi), math.sin(psi)
        hx = c * self._xs - s * self._ys           # head offset, nav frame
        hy = s * self._xs + c * self._ys
        bx0, bx1, by0, by1 = self._box
        lo_x = bx0 - hx if hx < 0.0 else bx0       # X >= bx0 and X + hx >= bx0
        hi_x = bx1 - hx if hx > 0.0 else bx1       # X <= bx1 and X + hx <= bx1
        lo_y = by0 - hy if hy < 0.0 else by0
        hi_y = by1 - hy if hy > 0.0 else by1
        if lo_x <= X <= hi_x and lo_y <= Y <= hi_y:
            return y, []
        hits = []
        Xd = c * u - s * v                          # CoM velocity, nav frame (through the water)
        Yd = s * u + c * v
        # head velocity from yaw: d(hx)/dt = -r hy, d(hy)/dt = r hx
        if X < lo_x:
            head = hx < 0.0
            hits.append(("head" if head else "com", "west_wall", max(0.0, -(Xd - r * hy if head else Xd))))
            X = lo_x
            Xd = max(Xd, 0.0)
            if hx < 0.0 and -r * hy < 0.0:          # head in contact, yaw swings it further in
                r = 0.0
        elif X > hi_x:
            head = hx > 0.0
            hits.append(("head" if head else "com", "east_wall", max(0.0, Xd - r * hy if head else Xd)))
            X = hi_x
            Xd = min(Xd, 0.0)
            if hx > 0.0 and -r * hy > 0.0:
                r = 0.0
        if Y < lo_y:
            head = hy < 0.0
            hits.append(("head" if head else "com", "south_wall", max(0.0, -(Yd + r * hx if head else Yd))))
            Y = lo_y
            Yd = max(Yd, 0.0)
            if hy < 0.0 and r * hx < 0.0:
                r = 0.0
        elif Y > hi_y:
            head = hy > 0.0
            hits.append(("head" if head else "com", "north_wall", max(0.0, Yd + r * hx if head else Yd)))
            Y = hi_y
            Yd = min(Yd, 0.0)
            if hy > 0.0 and r * hx > 0.0:
                r = 0.0
        out = list(y)
        out[0] = c * Xd + s * Yd                    # back to body rates, h(psi)^T
        out[1] = -s * Xd + c * Yd
        out[2] = r
        out[3] = X
        out[4] = Y
        return tuple(out), hits

    def _cylinder_contact(self, y: tuple) -> tuple[tuple, list]:
        """Push the CoM and the head out of the cylinder (inelastic bumper).

        Returns (state, [(body, 'cylinder', speed towards the centre before the correction, m/s)]).
        """
        u, v, r, X, Y, psi = y[:6]
        rc = self._r_cyl
        c, s = math.cos(psi), math.sin(psi)
        hx = c * self._xs - s * self._ys
        hy = s * self._xs + c * self._ys
        hits = []
        for body, ox, oy in (("com", 0.0, 0.0), ("head", hx, hy)):
            px, py = X + ox, Y + oy
            d = math.hypot(px, py)
            if d >= rc:
                continue
            if d > 0.0:
                nx, ny = px / d, py / d             # outward normal at the point
            else:
                nx, ny = 1.0, 0.0
            Xd = c * u - s * v
            Yd = s * u + c * v
            pvx = Xd - r * oy                       # the point's velocity, nav frame
            pvy = Yd + r * ox
            hits.append((body, "cylinder", max(0.0, -(pvx * nx + pvy * ny))))
            X += (rc - d) * nx                      # onto the circle, heading kept
            Y += (rc - d) * ny
            vn = Xd * nx + Yd * ny
            if vn < 0.0:                            # CoM moving towards the centre: stopped
                Xd -= vn * nx
                Yd -= vn * ny
            if body == "head" and (-r * oy * nx + r * ox * ny) < 0.0:   # yaw swings the head in
                r = 0.0
            u = c * Xd + s * Yd
            v = -s * Xd + c * Yd
        if not hits:
            return y, []
        out = list(y)
        out[0], out[1], out[2], out[3], out[4] = u, v, r, X, Y
        return tuple(out), hits

    def _ping(self, t: float, X: float, Y: float, psi: float):
        head = self._head
        if head.mode == "off":
            return None
        failed = self._fail_mode != "none" and t >= self._fail_at - _T_EPS
        if failed and self._fail_mode == "silent":
            return None
        bearing = head.bearing
        if failed:
            rng_m = 0.0 if self._fail_mode == "no_return" else self._noise.garbage()
        else:
            c = math.cos(psi)
            s = math.sin(psi)
            px = X + c * self._xs - s * self._ys   # head position, r_s of eq 19
            py = Y + s * self._xs + c * self._ys
            true_r = beam_range(px, py, psi + bearing, self._offsets, self._bounds, self._r_cyl, self._max_range)
            rng_m = self._noise.apply(true_r)
        psi_meas = self._ping_gyro.heading(psi)
        if self._gyro_fail_mode != "none" and t >= self._gyro_fail_at - _T_EPS:
            psi_meas = math.nan if self._gyro_fail_mode == "nan" else self._gyro_last[0]
        head.advance()
        return (t, bearing, rng_m, psi_meas)


def _t_s_reads(self):
    """What the compiled ticks read in place of `World.t_s`'s getter (sim/_worldtime.h)."""
    return self._t_now if self._core is None else self._core.t_now


def plain_t_s():
    """`World.t_s` when it is a read-only property whose getter does what
    sim/_worldtime.h's ``sim_world_t_s`` does without calling it (the same
    instructions as `_t_s_reads`), for the compiled ticks (engine/_fused.c,
    sim/_ringtick.c); else None, and they read ``world.t_s``."""
    import dis
    prop = World.__dict__.get("t_s")
    if type(prop) is not property or prop.fset is not None or prop.fdel is not None:
        return None

    def steps(fn):
        return [(i.opname, i.argval) for i in dis.get_instructions(fn) if i.opname not in ("RESUME", "NOP")]
    try:
        same = steps(prop.fget) == steps(_t_s_reads)
    except TypeError:                   # a getter that is not a Python function
        same = False
    return prop if same else None


#: World's own functions of the tick's four calls, as this module defined them
#: (a class's method replaced later, e.g. by engine.bench.levels_timed, is not one).
_OWN_CALLS = tuple(World.__dict__[name] for name in ("sensors", "truth", "set_head", "step"))
#: their code objects then (a function whose ``__code__`` was replaced is not World's own)
_OWN_CODES = tuple(fn.__code__ for fn in _OWN_CALLS)


def compiled_calls():
    """What the compiled ticks (engine/_fused.c, sim/_ringtick.c; sim/_worldcall.h)
    need to make `World.sensors`, `truth`, `set_head` and `step`'s compiled
    branch without the function's frame when the method a world's call finds
    is World's own: ``(World, sensors, truth, set_head, step, sim._world.C_API)``
    (`_OWN_CALLS`); None when the compiled world is not used (`COMPILED`), and
    every call is the method's, as when one of the functions has had its
    ``__code__`` replaced since the import (the C checks it keeps its code
    from then on)."""
    if not COMPILED or any(fn.__code__ is not code for fn, code in zip(_OWN_CALLS, _OWN_CODES)):
        return None
    return (World, *_OWN_CALLS, _cworld.C_API)
