"""Sonar segmentation, ping by ping: Marco & Healey, Figure 3 (section 4).

The filter is initialised with an average range ``r_bar`` from pings at a
fixed bearing. Then every return is

1. tested for feasibility: a range of 0 (no return) or above ``r_max`` is
   ignored and replaced by the current average ``r_bar``; the scan proceeds;
2. if within ``+-dr`` of ``r_bar``, stored in the current segment and
   averaged into ``r_bar`` (a cumulative mean over the segment);
3. otherwise it opens a candidate with the secondary average ``r_new``;
   a new segment is declared once the next ``n_min`` returns agree with
   ``r_new`` (within ``+-dr``): the current average becomes ``r_new`` and the
   old segment ends at ``i - n_min`` (just before the candidate's first
   return), and is emitted. If fewer than ``n_min`` agree and a return falls
   near the previous average, the candidate was a false alarm: its returns
   are absorbed into the current segment and the scan goes on with ``r_bar``.

A segment also closes at the end of a sweep pass (:meth:`Segmenter.end_pass`).

Choices the paper leaves open (documented here, tested in
``tests/test_tactical_segmentation.py``):

- replaced (infeasible) returns are stored as pixels with range ``r_bar``
  but do not change the average;
- absorbed false-alarm returns are stored as pixels with range ``r_bar``
  too: they are noise, and a false short range kept at a wall segment's
  centre would make it pass Figure 4 (centre closer than the edges and in
  front of the neighbours);
- an infeasible return while a candidate is open is "ignored" in the
  paper's sense: it neither confirms nor refutes the candidate (only measured
  agreeing returns count towards ``n_min``) and is kept as a candidate pixel
  with range ``r_new``. (Replacing it by ``r_bar`` would make every drop-out
  inside the cylinder's ~6 pixels a false alarm: on the simulated clean tank
  that lost 4 sweeps in 100 instead of 1.)
- the pings at the fixed bearing only set ``r_bar``; they are not pixels;
- a return that agrees with neither ``r_new`` nor ``r_bar`` (a "third
  range", as on a wall seen at grazing incidence, whose range changes by more
  than ``dr`` every step or two) means the scan has left the old segment: it
  ends before the candidate, the candidate's few returns become a short
  segment of their own (Figure 4 rejects it for its size) and the return
  opens a new candidate. Absorbing them instead would glue a steep wall onto
  the cylinder segment in front of it.
- neighbours (``Segment.prev_r_m``, ``next_r_m``, for Figure 4's "in front
  of" test) are segments of at least ``neighbour_min`` pixels
  (``TacticalParams.neighbour_min_pixels``, default 2): a lone return that
  agreed with neither side (a false range) is a one-pixel segment of its
  own, and is not a neighbour: the previous neighbour is the last segment
  with enough pixels, and a segment that closes on a lone-return candidate
  takes as its next neighbour the range that opens the candidate after
  it. With 1, every segment is a neighbour: a false range just before the
  cylinder's first pixel (nearer than it) then refused the cylinder as
  ``behind_neighbour``.
"""

from __future__ import annotations

import collections

from tactical.params import TacticalParams

#: Segments longer than this (walls) get no raw pings about them: no cylinder
#: segment is that long (the range test's bound at the envelope's 1.2 m is
#: about 30 pixels).
RAW_SEGMENT_MAX = 64

#: A stored pixel: (t_s, bearing_rad, range_m, psi_rad) with the body-relative
#: head bearing, the (possibly replaced) range and the gyro heading at the ping.
Ping = tuple


class Segment:
    """A closed segment of contiguous sonar pixels.

    Attributes
    ----------
    pings : list of (t_s, bearing_rad, range_m, psi_rad)
        The pixels in scan order (at most ``segment_store_max`` are kept).
    measured : list of bool
        Parallel to ``pings``: False for a pixel whose range was replaced by
        ``r_bar`` (infeasible return or absorbed false alarm).
    n : int
        Pixel count (Figure 4's ``n``), including replaced and absorbed ones
        and any beyond the stored maximum.
    n_replaced : int
        Pixels whose range was infeasible and replaced by ``r_bar``.
    n_absorbed : int
        False-alarm pixels absorbed into the segment.
    r_mean_m : float
        The running average ``r_bar`` of the segment when it closed, m.
    prev_r_m : float or None
        ``r_mean_m`` of the segment before this one in the same pass, m;
        None at the start of a pass.
    next_r_m : float or None
        Average ``r_new`` of the segment that closed this one, m; None when
        the segment closed at the end of a pass.
    raw : list of ping tuples
        The pings of the same pass from up to ``edge_keep`` before the
        segment's first pixel to the ping that closed it, with their ranges
        as measured (0 for no return), in scan order; empty for a segment
        longer than ``RAW_SEGMENT_MAX``. With them the segment's angular
        edges can be bracketed from the raw returns (tactical/relpos.py
        ``edge_bearing``), whatever the segmentation made of a false range
        or a drop-out at or near an edge.
    raw_first : int
        Index in ``raw`` of the segment's first pixel.
    """

    __slots__ = ("pings", "measured", "n", "n_replaced", "n_absorbed", "r_mean_m", "prev_r_m",
                 "next_r_m", "raw", "raw_first")

    def __init__(self) -> None:
        self.pings: list = []
        self.measured: list = []
        self.n = 0
        self.n_replaced = 0
        self.n_absorbed = 0
        self.r_mean_m = 0.0
        self.prev_r_m: float | None = None
        self.next_r_m: float | None = None
        self.raw: list = []
        self.raw_first = 0

    @property
    def ranges(self) -> list:
        """Stored ranges in scan order, m."""
        return [p[2] for p in self.pings]

    def __repr__(self) -> str:
        return (f"Segment(n={self.n}, r_mean_m={self.r_mean_m:.3f}, prev_r_m={self.prev_r_m}, "
                f"next_r_m={self.next_r_m}, replaced={self.n_replaced}, absorbed={self.n_absorbed})")


class Segmenter:
    """Incremental Figure 3 segmentation.

    Parameters
    ----------
    dr_m : float
        Half-width of the agreement band, m.
    r_max_m : float
        Maximum feasible range, m.
    n_min : int
        Agreeing returns (after the opening one) that confirm a new segment.
    n_init : int
        Feasible fixed-bearing pings averaged into the initial ``r_bar``.
    store_max : int
        Pixels stored per segment (the count goes on beyond it).
    edge_keep : int
        Raw pings kept before a closed segment's first pixel
        (``Segment.raw``).
    neighbour_min : int
        Least pixels of a neighbour (module docstring); 1 (the default of
        this class): every segment. :meth:`from_params` takes
        ``TacticalParams.neighbour_min_pixels``.

    Notes
    -----
    Cost per :meth:`add`: a handful of float comparisons and a list append.
    """

    __slots__ = ("dr", "r_max", "n_min", "n_init", "store_max", "_init_sum", "_init_n",
                 "initialised", "r_bar", "_k", "_seg", "_cand", "_cand_meas", "_cand_ok", "_r_new", "_prev_r",
                 "_raw", "edge_keep", "false_alarms", "replaced", "neighbour_min")

    def __init__(self, dr_m: float, r_max_m: float, n_min: int, n_init: int,
                 store_max: int = 400, edge_keep: int = 12, neighbour_min: int = 1) -> None:
        if not dr_m > 0 or not r_max_m > 0:
            raise ValueError(f"Segmenter: dr_m and r_max_m must be > 0, got {dr_m!r}, {r_max_m!r}")
        if n_min < 1 or n_init < 1 or store_max < 1 or neighbour_min < 1:
            raise ValueError(f"Segmenter: n_min, n_init, store_max, neighbour_min must be >= 1, got "
                             f"{n_min!r}, {n_init!r}, {store_max!r}, {neighbour_min!r}")
        self.dr = float(dr_m)
        self.r_max = float(r_max_m)
        self.n_min = int(n_min)
        self.n_init = int(n_init)
        self.store_max = int(store_max)
        self.edge_keep = int(edge_keep)
        self.neighbour_min = int(neighbour_min)
        self.false_alarms = 0
        self.replaced = 0
        self.reset()

    @classmethod
    def from_params(cls, p: TacticalParams) -> "Segmenter":
        """Build from :class:`~tactical.params.TacticalParams`."""
        return cls(p.dr_m, p.r_max_m, p.n_min, p.n_init, p.segment_store_max,
                   neighbour_min=p.neighbour_min_pixels)

    def reset(self) -> None:
        """Forget everything: the next pings re-initialise ``r_bar``."""
        self._init_sum = 0.0
        self._init_n = 0
        self.initialised = False
        self.r_bar = 0.0
        self._k = 0
        self._seg = Segment()
        self._cand: list | None = None
        self._cand_meas: list = []
        self._cand_ok = 0
        self._r_new = 0.0
        self._prev_r: float | None = None
        # raw pings of this pass, newest last (Segment.raw)
        self._raw: collections.deque = collections.deque(maxlen=RAW_SEGMENT_MAX + 2 * self.edge_keep + 8)

    def feasible(self, rng_m: float) -> bool:
        """Figure 3 feasibility test: ``0 < range <= r_max``."""
        return 0.0 < rng_m <= self.r_max

    @property
    def candidate_len(self) -> int:
        """Returns in the open candidate (0 if none)."""
        return len(self._cand) if self._cand is not None else 0

    @property
    def current_n(self) -> int:
        """Pixels in the segment being built."""
        return self._seg.n

    def _join(self, ping: tuple, measured: bool) -> None:
        """A return within +-dr of r_bar joins the segment (Figure 3): a
        measured one updates the running average, a replaced one is counted."""
        seg = self._seg                  # _store, inline: the common case of every ping
        if seg.n < self.store_max:
            seg.pings.append(ping)
            seg.measured.append(measured)
        seg.n += 1
        if measured:
            self._k += 1
            self.r_bar += (ping[2] - self.r_bar) / self._k
        else:
            seg.n_replaced += 1

    def _store(self, ping: tuple, measured: bool) -> None:
        seg = self._seg
        if seg.n < self.store_max:
            seg.pings.append(ping)
            seg.measured.append(measured)
        seg.n += 1

    def _absorb_candidate(self) -> None:
        """False alarm: the candidate's returns become pixels of the current
        segment with range ``r_bar``, like an infeasible return (average
        unchanged)."""
        cand = self._cand
        self._cand = None
        if cand:
            self.false_alarms += 1
            r_bar = self.r_bar
            for ping in cand:
                self._store((ping[0], ping[1], r_bar, ping[3]), False)
            self._seg.n_absorbed += len(cand)

    def _take_candidate(self) -> None:
        """The candidate becomes the current segment, r_new the average."""
        cand = self._cand
        self._cand = None
        seg = self._seg
        r_new = self._r_new
        seg.pings.extend(cand)
        seg.measured.extend(self._cand_meas)
        seg.n = len(cand)
        seg.n_replaced = len(cand) - self._cand_ok
        self.r_bar = r_new
        self._k = self._cand_ok

    def _close(self, next_r: float | None) -> Segment | None:
        seg = self._seg
        self._seg = Segment()
        if seg.n == 0:
            return None
        seg.r_mean_m = self.r_bar
        seg.prev_r_m = self._prev_r
        seg.next_r_m = next_r
        if seg.n >= self.neighbour_min:
            self._prev_r = self.r_bar           # a lone return is no neighbour (module docstring)
        if seg.pings and seg.n <= RAW_SEGMENT_MAX:
            # the raw pings about it (every ping is one pixel of some segment,
            # so the segment's pixels are contiguous in the ring)
            t0 = seg.pings[0][0]
            raw, before = [], 0
            for q in reversed(self._raw):
                raw.append(q)
                if q[0] < t0:
                    before += 1
                    if before >= self.edge_keep:
                        break
            raw.reverse()
            seg.raw, seg.raw_first = raw, before
        return seg

    def add(self, t_s: float, bearing_rad: float, rng_m: float, psi_rad: float) -> Segment | None:
        """Process one ping.

        Parameters
        ----------
        t_s : float
            Ping time, s.
        bearing_rad : float
            Body-relative head bearing, rad.
        rng_m : float
            Measured range, m (0 = no return).
        psi_rad : float
            Gyro heading at the ping, rad.

        Returns
        -------
        Segment or None
            The segment this ping closed (a new one was confirmed), if any.
        """
        ok = 0.0 < rng_m <= self.r_max
        if not self.initialised:
            if ok:
                self._init_sum += rng_m
                self._init_n += 1
                if self._init_n >= self.n_init:
                    self.r_bar = self._init_sum / self._init_n
                    self._k = 1
                    self.initialised = True
            return None
        ping = (t_s, bearing_rad, rng_m, psi_rad)      # as measured (the raw ring), and the pixel if feasible
        self._raw.append(ping)
        dr = self.dr
        cand = self._cand
        if not ok:
            # Figure 3: an infeasible return is ignored, its range set to the
            # current average, and the scan proceeds. While a candidate is
            # being examined it neither confirms nor refutes it.
            self.replaced += 1
            if cand is not None:
                cand.append((t_s, bearing_rad, self._r_new, psi_rad))
                self._cand_meas.append(False)
                return None
            rng_m = self.r_bar
            ping = (t_s, bearing_rad, rng_m, psi_rad)
        if cand is None:
            if abs(rng_m - self.r_bar) <= dr:
                self._join(ping, ok)
                return None
            self._cand = [ping]
            self._cand_ok = 1
            self._cand_meas = [True]
            self._r_new = rng_m
            return None
        if abs(rng_m - self._r_new) <= dr:
            cand.append(ping)
            self._cand_meas.append(True)
            self._cand_ok += 1
            self._r_new += (rng_m - self._r_new) / self._cand_ok
            if self._cand_ok > self.n_min:
                # n_min returns agreed after the opener: new segment; the old
                # one ends at i - n_min.
                closed = self._close(self._r_new)
                self._take_candidate()
                return closed
            return None
        if abs(rng_m - self.r_bar) <= dr:
            # Inconsistent with r_new and near the previous average: a false
            # alarm, absorbed; the scan goes on with r_bar.
            self._absorb_candidate()
            self._join(ping, ok)
            return None
        # Near neither average (a third range): the scan has left the old
        # segment, which ends before the candidate; the candidate's returns,
        # too few to confirm, form a segment of their own (which Figure 4
        # rejects for its size); this return opens a new candidate. A
        # candidate too short to be a neighbour: the old segment's next
        # neighbour is this return's range instead.
        closed = self._close(self._r_new if len(cand) >= self.neighbour_min else rng_m)
        self._take_candidate()
        self._cand = [ping]
        self._cand_ok = 1
        self._cand_meas = [True]
        self._r_new = rng_m
        return closed

    def end_pass(self) -> Segment | None:
        """End of a sweep pass: an open candidate is absorbed (too few
        returns to confirm it) and the current segment closes.

        Returns
        -------
        Segment or None
            The closed segment (``next_r_m`` None), or None if it was empty
            or the filter is not initialised. The next pass starts with the
            current ``r_bar`` and no previous neighbour.
        """
        if not self.initialised:
            return None
        self._absorb_candidate()
        closed = self._close(None)
        self._prev_r = None
        self._raw.clear()
        return closed
