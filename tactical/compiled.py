"""The tactical level's compiled twins (tactical/_tact.c, tactical/_fit.c), and the switch.

`tactical/_tact.c` (a CPython extension, built by ``make lib``) holds the
compiled twins of the per-tick pieces of the level: the sonar head
manager (`tactical.sonar_manager.SonarManager`), a trajectory's sample
(`tactical.guidance.Trajectory.sample`), the common case of the
navigator's pose at the tick (`TacticalNavigator._pose_now`) and
`tactical.segmentation.Segmenter.add` for the pings that close no segment
(run by the compiled sonar tick for the classes registered below;
tests/test_segment_add_compiled.py). Each gives the
same bits as its Python reference (tests/test_tactical_compiled.py); where
the Python code would raise or take a path of its own, the compiled sample
and pose decline (return None) and the Python code runs.

`tactical/_fit.c` holds the numeric cores of the slow ticks: the cylinder
fit's Gauss-Newton loop and its pixels (`tactical.relpos.fit_position`),
the edge bearing's walks through a pass's raw pings
(`tactical.relpos._edge`), the planner's two sampling loops
(`tactical.guidance._cruise_speed`, `_worst_points`), the numbers of its
candidates' profiles and turns (`guidance.RestToRest`, `guidance._turn`),
the plan record's polyline (`guidance.Path.polyline`) and ``round(x, n)``
for the navigator's log records (`round_dec`), its pooled range noise
(`range_var`), Figure 4's "range" test (`tactical.cylinder.classify`) and a cylinder
segment's whole fix (`tactical.relpos.cylinder_fix`), with math.hypot and
math.atan2 computed as CPython computes them (common/_pymath.h). They
decline by returning NotImplemented, and the Python references run
(tests/test_fit_compiled.py, tests/test_slow_ticks_compiled.py,
tests/test_plan_compiled.py).

The level uses them when the modules are built and the environment variable
``PHOENIX_TACT_COMPILED`` is not ``0`` (read once, at import); with ``0``,
or without a module, every piece of it runs its Python reference.
"""

from __future__ import annotations

import os
import sys

__all__ = ["COMPILED", "COMPILED_ENV", "FIT_COMPILED", "SonarManager", "classify", "cruise_speed", "cylinder_fix", "edge_walk", "estimate",
           "fit", "pixels", "polyline", "pose_now", "range_var", "rest_numbers", "round_dec", "sample", "sonar", "turn_numbers", "worst_points"]

#: The environment variable that selects the Python references (``0``).
COMPILED_ENV = "PHOENIX_TACT_COMPILED"

try:
    from tactical import _tact
except ImportError:          # not built (``make lib``): the Python references
    _tact = None
try:
    from tactical import _fit
except ImportError:
    _fit = None

#: Whether the tactical level uses tactical/_tact.c.
COMPILED = _tact is not None and os.environ.get(COMPILED_ENV, "1") != "0"

#: Whether this interpreter's math.hypot is the algorithm common/_pymath.h
#: reproduces (CPython up to 3.11; from 3.12 on it differs for subnormal
#: arguments, docs/PERFORMANCE.md 16.review), so that tactical/_fit.c gives
#: the Python references' bits.
PYMATH_MATCHES = sys.version_info < (3, 12)

#: Whether the tactical level uses tactical/_fit.c (the same switch; only
#: where `PYMATH_MATCHES`).
FIT_COMPILED = _fit is not None and os.environ.get(COMPILED_ENV, "1") != "0" and PYMATH_MATCHES

#: The compiled twins, or None where the Python references run.
SonarManager = _tact.SonarManager if COMPILED else None
sample = _tact.sample if COMPILED else None
pose_now = _tact.pose_now if COMPILED else None
estimate = _tact.estimate if COMPILED else None
sonar = _tact.sonar if COMPILED else None
fit = _fit.fit if FIT_COMPILED else None
cruise_speed = _fit.cruise_speed if FIT_COMPILED else None
worst_points = _fit.worst_points if FIT_COMPILED else None
edge_walk = _fit.edge_walk if FIT_COMPILED else None
polyline = _fit.polyline if FIT_COMPILED else None
rest_numbers = _fit.rest_numbers if FIT_COMPILED else None
turn_numbers = _fit.turn_numbers if FIT_COMPILED else None
round_dec = _fit.round_dec if FIT_COMPILED else None
pixels = _fit.pixels if FIT_COMPILED else None
range_var = _fit.range_var if FIT_COMPILED else None
classify = _fit.classify if FIT_COMPILED else None
cylinder_fix = _fit.cylinder_fix if FIT_COMPILED else None
if COMPILED:
    # the classes whose Segmenter.add the compiled sonar tick runs (tactical/_tact.c seg_add)
    from tactical.segmentation import Segment as _Segment, Segmenter as _Segmenter
    _tact.segmenter(_Segmenter, _Segmenter.add, _Segment)
#: The packed trajectory's layout (guidance.Trajectory._packed): doubles before the pieces, per piece.
PACKED_HEAD = _tact.PACKED_HEAD if _tact is not None else None
PIECE = _tact.PIECE if _tact is not None else None
