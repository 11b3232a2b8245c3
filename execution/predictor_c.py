"""ctypes wrapper of execution/_predictor.c: one predictor interval in one call.

`Interval` packs a predictor's constants once and carries its state over
one interval of a tick, what `execution.predictor.Predictor._adv` does with
`execution.predictor.advance` (eqs 4, 5 and the shaft lag, RK4) and
`execution.predictor.propagate_cov` (the 4 x 4 covariance) when the filter
has no augmented bias state. The Python functions stay the reference: the
compiled interval gives the same bits (tests/test_predictor_compiled.py), and
where the Python code would raise or a number is not finite it declines
(`Interval.run` returns None) and the caller runs the Python code.

Plain C; ``make setup`` (``make lib``) builds ``execution/_predictor.so``.
The wrapper checks its layout with ctypes, then imports the library's
Python entry ``adv`` (it reads the arguments straight from the Python
objects: no packing) and calls the plain C function through ctypes only
when a library has no such entry. Without it, or with the
environment variable ``PHOENIX_EXEC_COMPILED=0`` (default ``1``), `COMPILED`
is False and the predictor runs in Python, with the same results.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.machinery
import importlib.util
import os
import struct
import sys

__all__ = ["COMPILED", "COMPILED_ENV", "KALMAN_UPDATE", "LIBRARY", "LOAD_ERROR", "NOISE_LIMITED",
           "TRIM", "FIND", "CONSISTENCY", "FIX_UPDATE", "GATE", "FIX_NEW", "STEP_API", "Interval", "noise_limited"]

#: Environment variable: ``0`` makes the predictor use the Python reference
#: even when the compiled interval is built (the results are the same).
COMPILED_ENV = "PHOENIX_EXEC_COMPILED"

#: The shared library ``make lib`` builds from execution/_predictor.c.
LIBRARY = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_predictor.so")

# the array layouts of _predictor.c (its enums K_*, I_*, O_*)
_K_N = 19
_I_N = 39
_O_N = 25
_PACK_IN = struct.Struct(f"<{_I_N}d")
_UNPACK_OUT = struct.Struct(f"<{_O_N}d")
_PACK_D = struct.Struct("=d")     # a native double, as ctypes lays them out


def _load():
    """(the library's interval function, None) or (None, why it is not used)."""
    if not os.path.exists(LIBRARY):
        return None, f"{LIBRARY} is not built (make lib)"
    try:
        lib = ctypes.CDLL(LIBRARY)
    except OSError as exc:
        return None, f"{LIBRARY} does not load: {exc}"
    layout = lib.phoenix_predictor_layout
    layout.argtypes = (ctypes.c_int,)
    layout.restype = ctypes.c_int
    got = tuple(layout(i) for i in range(3))
    if got != (_K_N, _I_N, _O_N):
        return None, (f"{LIBRARY} has the layout {got}, this wrapper {(_K_N, _I_N, _O_N)}: "
                      "rebuild it (make lib)")
    fn = lib.phoenix_predictor_adv
    fn.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
    fn.restype = ctypes.c_int
    return fn, None


def _entry():
    """The library's Python entries ``adv``, ``step`` and ``replay`` and its capsule
    ``STEP_API`` (execution/_predictor.c: the record step for the level's
    compiled tick, execution/_law.c), or None for those it has not (a
    library built without them: ctypes is used)."""
    try:
        loader = importlib.machinery.ExtensionFileLoader("execution._predictor", LIBRARY)
        spec = importlib.util.spec_from_file_location("execution._predictor", LIBRARY,
                                                      loader=loader)
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
        return (mod.adv, mod.step, getattr(mod, "replay", None), getattr(mod, "STEP_API", None),
                getattr(mod, "kalman_update", None), getattr(mod, "noise_limited", None),
                getattr(mod, "trim", None), getattr(mod, "adv_state", None),
                getattr(mod, "consistency", None), getattr(mod, "find", None),
                getattr(mod, "fix_update", None), getattr(mod, "gate", None),
                getattr(mod, "fix_new", None))
    except (ImportError, AttributeError):
        return (None,) * 13


_FN, LOAD_ERROR = _load()
#: STEP_API: the capsule through which execution/_law.c's compiled tick makes
#: the record step (`Interval.step`'s work); None without the library's entries
(_ADV, _STEP, _REPLAY, STEP_API, _KALMAN, _NOISE, _TRIM, _ADV_STATE, _CONS, _FIND, _FIX_UPDATE, _GATE,
 _FIX_NEW) = _entry() if _FN is not None else (None,) * 13

#: Whether `Interval` may be used: the library is built and loads, and
#: ``PHOENIX_EXEC_COMPILED`` is not ``0``. `LOAD_ERROR` says why not, when
#: the library is the reason.
COMPILED = _FN is not None and os.environ.get(COMPILED_ENV, "1") != "0"

#: The Python references below sum with ``sum()``, which adds floats left to
#: right up to CPython 3.11 (the compiled twins do the same) and with a
#: compensated sum from 3.12 on: there the twins are not used.
_SUM_LEFT_TO_RIGHT = sys.version_info < (3, 12)

#: ``kalman_update(x, C, z, r, position_only)``: a position fix's Kalman
#: update compiled (`execution.predictor.kalman_update`, the same bits; None
#: where the Python code must run it: not exact floats, or S singular);
#: None itself without `COMPILED` or a library built without it
KALMAN_UPDATE = _KALMAN if COMPILED and _SUM_LEFT_TO_RIGHT else None

#: ``noise_limited(innov, n, threshold)``: the innovations' zero-mean test
#: compiled (`execution.innovation_test.noise_limited` with the threshold
#: given, the same result; None where the Python code must run it); None
#: itself as `KALMAN_UPDATE` is
NOISE_LIMITED = _NOISE if COMPILED and _SUM_LEFT_TO_RIGHT else None

#: ``trim(hist, applied, history_s)``: `execution.predictor.Predictor._trim`
#: compiled (True: trimmed, False: nothing to trim, None: the Python code must
#: do it), the dropped history records kept for the compiled record step to
#: build its next record in: the same history in fewer new objects (a trim
#: no longer frees some 43 records at once); None without `COMPILED`
TRIM = _TRIM if COMPILED else None

#: ``find(hist, T)``: `execution.predictor.Predictor._index` compiled (the
#: record at or before T, None where the Python code must search); None
#: without `COMPILED`
FIND = _FIND if COMPILED else None

#: ``consistency(cons, lo, T, nfix, nmin, oX, oY)``: the consistency gate's
#: distance compiled (`execution.predictor.Predictor._gate`, the same float;
#: -1.0 when not judged, None where the Python code must run); it computes
#: math.hypot as CPython up to 3.11 does (common/_pymath.h), so None itself
#: as `KALMAN_UPDATE` is
CONSISTENCY = _CONS if COMPILED and _SUM_LEFT_TO_RIGHT else None

#: ``fix_update(state, Xv, Yv, T, r, position_only)``: `Predictor._update` in
#: 'kalman' mode on a 4 x 4 state whose fix does not update the current (the
#: state after the fix, None where the Python code must run): `KALMAN_UPDATE`
#: with the state around it, so None itself as that is
FIX_UPDATE = _FIX_UPDATE if COMPILED and _SUM_LEFT_TO_RIGHT else None

#: ``gate(pred, state, T, Xv, Yv, r, station)``: `Predictor._gate` compiled
#: with the predictor's state where the Python lines keep it (the innovations'
#: and NIS deques, the thrust scale, the latch, the consistency history, the
#: reject counters: the same objects changed in the same order; the latch's
#: update, math.fsum and `Interval.set_q_thrust` called as the lines call
#: them); None where the Python lines must run. Its consistency distance is
#: `CONSISTENCY`'s, so None itself as that is
GATE = _GATE if COMPILED and _SUM_LEFT_TO_RIGHT else None

#: ``fix_new(spec, pred, T, Xv, Yv, var)``: `Predictor.add_fix` of the usual
#: delayed fix (into the stored history, none applied after the record
#: before it) in one call: the lines of add_fix, _replay_fix, _index,
#: _replay_new, _kpsi, _adv, _gate, _update, _r_used, fix_var and
#: _replay_rest made in C in their order, calling what they call (the
#: compiled interval's adv_state and replay, `FIND`, `GATE`, `FIX_UPDATE`,
#: read where the lines read them; where one answers None, the method with
#: the rest of the lines); the fix's record, or None before anything changed
#: where add_fix's lines must run (execution/_predictor.c says when). None
#: itself as `GATE` is
FIX_NEW = _FIX_NEW if COMPILED and _SUM_LEFT_TO_RIGHT else None


def noise_limited(innov, n: int, alpha: float, threshold: float, compiled: bool = True) -> bool:
    """`execution.innovation_test.noise_limited` with its ``threshold`` given:
    `NOISE_LIMITED` where it is used (and ``compiled``) and takes the case,
    else the Python reference (the same result)."""
    fast = NOISE_LIMITED if compiled else None
    got = fast(innov, n, threshold) if fast is not None else None
    if got is None:
        from execution import innovation_test
        got = innovation_test.noise_limited(innov, n, alpha, threshold)
    return got


#: Index of ``q_thrust`` in the constants array (the order `Interval` packs
#: them in, the C enum's K_QF).
_K_QF = 17


class Interval:
    """A predictor's compiled interval step (its constants bound).

    Parameters
    ----------
    vp : VehicleParams
        The model's M_x, M_y (kg), b_x, b_y (kg/m), alpha_x, alpha_y (N/V^2).
    lag : tuple of 4 floats or None
        Lag coefficients (ls, rs, blr, slr), 1/(V s); None: no lag (eq 6).
    substeps : int
        Least number of RK4 steps an interval (``predictor_substeps``).
    var_rate : float
        Growth of the scalar model variance, m^2/s.
    q, qp : float
        Process noise densities off station, m^2/s^3 and m^2/s.
    q_station, qp_station : float
        The same on a station tick.
    q_thrust : float
        ``kf_thrust_accel_s``, s: q grows by it times the squared modelled
        thrust acceleration off station.
    shaft_step_max : float
        Largest h times the linearised shaft rate per RK4 step.

    Raises
    ------
    RuntimeError
        The compiled library is not available (see `LOAD_ERROR`).
    """

    __slots__ = ("_k", "_kb", "_in", "_out", "_kp", "_ip", "_op", "_fn", "run", "step",
                 "replay", "trim", "adv_state", "constants")

    def __init__(self, vp, lag, substeps, var_rate, q, qp, q_station, qp_station, q_thrust,
                 shaft_step_max):
        if _FN is None:
            raise RuntimeError(f"the compiled predictor is not available: {LOAD_ERROR}")
        if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps < 10**9:
            raise ValueError(f"substeps must be an int in [1, 1e9), got {substeps!r}")
        a = (0.0, 0.0, 0.0, 0.0) if lag is None else tuple(float(x) for x in lag)
        if len(a) != 4:
            raise ValueError(f"lag must be 4 coefficients or None, got {lag!r}")
        k = (vp.M_x_kg, vp.M_y_kg, vp.b_x_kg_m, vp.b_y_kg_m, vp.alpha_x_N_V2, vp.alpha_y_N_V2,
             *a, 0.0 if lag is None else 1.0, float(substeps), var_rate, q, qp, q_station,
             qp_station, q_thrust, shaft_step_max)
        self._k = (ctypes.c_double * _K_N)(*(float(x) for x in k))
        self._in = (ctypes.c_double * _I_N)()
        self._out = (ctypes.c_double * _O_N)()
        self._kp = ctypes.addressof(self._k)
        self._ip = ctypes.addressof(self._in)
        self._op = ctypes.addressof(self._out)
        self._fn = _FN
        # the constants as the Python entry takes them; run: that entry with
        # them bound, or the ctypes call
        self._kb = bytearray(self._k)
        #: the constants as the Python entries take them (changed in place by
        #: `set_q_thrust`), for the level's compiled tick (execution/_law.c)
        self.constants = self._kb
        if _ADV is not None:
            self.run = functools.partial(_ADV, self._kb)
        else:
            self.run = self._run_ctypes
        # step(a, t, psi, r, grace): a whole tick without a fix from the last
        # history record a to the next (`Predictor.step`), or None (the
        # Python code does it); None without the library's Python entry
        self.step = functools.partial(_STEP, self._kb) if _STEP is not None else None
        # replay(hist, m, end, te, grace) -> m: the stored ticks of a fix's
        # replay before te (`Predictor._replay_fix`) carried from record m
        # on, up to where a fix falls or the Python code must go on; None
        # without the library's Python entry
        self.replay = functools.partial(_REPLAY, self._kb) if _REPLAY is not None else None
        # trim(hist, applied, history_s): `TRIM` (`Predictor._trim`), None
        # without it
        self.trim = TRIM
        # adv_state(state, a, t0, t1, kpsi, grace): `Predictor._adv` of a 4 x 4
        # state without kf_lag_gain, the state tuple at t1 or None (the Python
        # lines); None without the library's entry
        self.adv_state = (functools.partial(_ADV_STATE, self._kb) if _ADV_STATE is not None
                          else None)

    def set_q_thrust(self, q_thrust):
        """Set ``q_thrust`` (s) for the calls that follow: the force term's
        density after the predictor's NIS scale (``kf_thrust_adapt_*``),
        ``kf_thrust_accel_s`` times the scale, the same product the Python
        reference forms."""
        q = float(q_thrust)
        self._k[_K_QF] = q                              # what the ctypes call reads
        _PACK_D.pack_into(self._kb, 8 * _K_QF, q)       # and the Python entries

    def _run_ctypes(self, X, Y, u, v, P, cX, cY, o1, o2, o3, o4, C, w1, w2, w3, w4,
                    t0, t1, ta, psia, kpsi, bu, bv, station):
        """Carry a state over [t0, t1] (``run``: the library's Python entry
        with the same arguments and result, or this, through ctypes).

        Parameters
        ----------
        X, Y : float
            Position at t0, m.
        u, v : float
            Body rates at t0, m/s.
        P : float
            Scalar model variance, m^2 (inf allowed).
        cX, cY : float
            Nav-frame current entering eq 5 over the interval, m/s (0 when
            it does not).
        o1, o2, o3, o4 : float
            Shaft states (ls, rs, blr, slr) at t0, V.
        C : sequence of 16 floats
            Covariance of (X, Y, u, v), row-major.
        w1, w2, w3, w4 : float
            Applied V|V| per thruster, held, V^2.
        t0, t1 : float
            The interval, s.
        ta, psia, kpsi : float
            Heading model psia + kpsi (s - ta): s, rad, rad/s.
        bu, bv : float
            Body acceleration bias added to eq 4, m/s^2.
        station : bool
            A station tick (the station process noise).

        Returns
        -------
        tuple of 25 floats or None
            (X, Y, u, v, P, o1, o2, o3, o4, *C) at t1; None when the Python
            reference must do it (it would raise there, or a number is not
            finite).
        """
        _PACK_IN.pack_into(self._in, 0, X, Y, u, v, P, cX, cY, o1, o2, o3, o4, *C,
                           w1, w2, w3, w4, t0, t1, ta, psia, kpsi, bu, bv,
                           1.0 if station else 0.0)
        if self._fn(self._kp, self._ip, self._op):
            return None
        return _UNPACK_OUT.unpack_from(self._out)
