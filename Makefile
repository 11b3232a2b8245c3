# Phoenix local-area navigation: top-level entry points.
# Every target depends on `setup`, so a fresh machine needs no step first.

VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.setup-done
LIB     := bridge/lib/zmq4pl.so
# The world's compiled RK4 plant step (sim/_plant.c; sim.dynamics falls back to
# Python without it). -ffp-contract=off: no fused multiply-add, so the same
# bits as the Python step (tests/test_sim_dynamics.py).
PLANT   := sim/_plant.so
# The world's tick (sub-steps, bumpers, ping poses) and the sonar's ray cast in
# one call each (sim/_world.c, with sim/_rk4.h shared with sim/_plant.c);
# sim.world and sim.sonar run their Python references without it (or with
# PHOENIX_SIM_COMPILED=0). The same flags, the same bits.
WORLD   := sim/_world.so
# The schema's compiled fast check (bridge/_schemacheck.c; bridge.schema checks
# field by field in Python without it, with the same results).
SCHEMACHECK := bridge/_schemacheck.so
# An exact dict's pairs read as CPython 3.11's entries (common/_dictwalk.h, on
# _attrcache.h's layout): _schemacheck's and _csvrow's walks.
DICTWALK := common/_dictwalk.h common/_dictkeys.h
# A whole multipart message sent or received in one call (bridge/_zmqio.c, on
# the libzmq pyzmq loaded; bridge.wire sends frame by frame through pyzmq
# without it, or with PHOENIX_WIRE_COMPILED=0: the same frames).
ZMQIO := bridge/_zmqio.so
# The lockstep ring's usual one-way message received (decode, check, seq,
# dispatch) and sent (encode, frames, send) in one call each (bridge/_oneway.c,
# sending through bridge/_zmqio.c's C API; bridge.service and bridge.client
# run their Python paths without it, or with PHOENIX_RING_COMPILED=0: the
# same messages, refusals and bytes, tests/test_oneway_compiled.py).
ONEWAY := bridge/_oneway.so
# A service's usual request received (decode, check, seq, the handler) and
# its usual reply sent (checked copy, then the caller in this process or the
# encoded frames on the socket) in one call each (bridge/_reqrep.c, sending
# through bridge/_zmqio.c's C API; bridge.service runs its Python paths
# without it, or with PHOENIX_REQREP_COMPILED=0: the same messages, refusals
# and bytes, tests/test_reqrep_compiled.py).
REQREP := bridge/_reqrep.so
# The world's log lines in one call (sim/_csvrow.cc, C++17 for std::to_chars;
# sim/csvrow.py writes the same text in Python without it).
CSVROW  := sim/_csvrow.so
# The world's usual tick on the services' lockstep ring in one call
# (sim/_ringtick.c; PHOENIX_RING_COMPILED=0 runs SimService.step's Python lines,
# the same messages and bytes, tests/test_ringtick.py).
RINGTICK := sim/_ringtick.so
# The execution predictor's interval (eqs 4, 5, the lag, the covariance) in one
# call (execution/_predictor.c, plain C whose layout execution/predictor_c.py
# checks with ctypes before it calls the interval's Python entry; execution.predictor runs the Python reference
# without it). -fno-fast-math -ffp-contract=off: the same bits as the Python
# (tests/test_predictor_compiled.py).
PREDICTOR := execution/_predictor.so
# The execution level's control law of a tick (depth filter and law, sliding
# mode, lag command, eq 6) in one call (execution/_law.c; execution.law runs
# the Python reference without it); the same flags, the same bits
# (tests/test_law_compiled.py).
LAW := execution/_law.so
# The execution service's usual sensors turn on the lockstep ring in one call
# (execution/_ringturn.c: serve_level's handler and Sender.send_bytes without
# their Python frames; PHOENIX_RING_COMPILED=0 keeps the Python handler, the
# reference, tests/test_ringturn_compiled.py).
XTURN := execution/_ringturn.so
# The tactical level's per-tick numerics (tactical/_tact.c: the sonar head
# manager, a trajectory's sample, the pose at the tick, a tick of
# on_estimate without events; tactical.compiled runs the Python references
# without it, or with PHOENIX_TACT_COMPILED=0); the same flags, the same bits
# (tests/test_tactical_compiled.py).
TACT := tactical/_tact.so
# The in-process engine's usual lockstep tick in one call (engine/_fused.c:
# the world service's tick, the bridge's two requests and replies, the
# handlers around the levels; engine.fused runs the Python lines without it,
# or with PHOENIX_ENGINE_COMPILED=0: the same bytes, tests/test_engine_fused.py).
FUSED := engine/_fused.so
# The in-process engine's nav request with a fix in one call (engine/_held.c;
# engine/held.py keeps the Python request without it, or PHOENIX_HELD_COMPILED=0).
HELD  := engine/_held.so
# The tactical level's slow-tick numerics (tactical/_fit.c: the cylinder fit's
# Gauss-Newton loop, the planner's two sampling loops, with CPython's own
# math.hypot and math.atan2 from common/_pymath.h; tactical.relpos and
# tactical.guidance run the Python references without it, or with
# PHOENIX_TACT_COMPILED=0); the same flags, the same bits
# (tests/test_fit_compiled.py).
FIT := tactical/_fit.so
# The tactical service's side of an exchange with the strategic level (the
# event handed over, the directive handled and the held head command
# released) in one call each (tactical/_xchg.c; tactical/service.py runs its
# Python methods without it, or with PHOENIX_XCHG_COMPILED=0).
XCHG := tactical/_xchg.so
# The tactical level's usual turn on the lockstep ring in one call
# (tactical/_ringturn.c: TacticalService.on_sonar with the navigator's
# compiled ticks and the head command's send; tactical/service.py registers
# the Python on_sonar without it, or with PHOENIX_RING_COMPILED=0).
TTURN := tactical/_ringturn.so
PYINC    = $$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["include"])')

MISSION  ?= five_pose
SCENARIO ?= paper_tank
SEED     ?= 1
MODE     ?= lockstep
WARP     ?= 1
# CPUs of a run's processes: auto | none | 0 | 0,1 (run/placement.py)
CPU      ?= auto
# how the run's services listen: auto (lockstep: ipc in the run folder) | ipc | tcp
TRANSPORT ?= auto
# scenario overrides, space-separated: SET="sonar.range_noise_m=0.05 tank.contacts='allowed'"
SET      ?=
# PAPER=1: the paper's method exactly (config/paper_mode.toml)
PAPER    ?=
# world, tactical and execution: services (a process each) | inproc (one process,
# lockstep only); docs/ENGINES.md. make regress/campaign/envelope default to inproc.
ENGINE   ?=
# make regress / make campaign (docs/CAMPAIGNS.md)
PATHS    ?= station_keep lost_target five_pose
WORKERS  ?=
SPEC     ?= campaigns/five_pose_mc.toml
ADDRESS  ?=
# make envelope (tools/envelope.py): missions per scenario, seed of the draws, scenarios
N        ?= 200
ENV_SEED ?= 2026
SCENARIOS ?= paper_tank noisy_sonar
# POSES=K: tours of K poses per mission instead of single poses (docs/GUIDANCE.md)
POSES    ?= 1
# make bench BENCH="bridge levels ticks five_pose": only those parts (default: all)
BENCH    ?=
# VIEW=1: serve the live web view of make mission / make console (view/README.md)
VIEW     ?=
RUN      ?= runs/latest

export PYTHONPATH := $(CURDIR)
export PHOENIX_ROOT := $(CURDIR)

.PHONY: setup lib test test-fast test-prolog test-python test-python-fast mission console bench regress campaign envelope clean replay

setup: $(STAMP) $(LIB) $(PLANT) $(WORLD) $(SCHEMACHECK) $(ZMQIO) $(ONEWAY) $(REQREP) $(CSVROW) $(RINGTICK) $(PREDICTOR) $(LAW) $(XTURN) $(TTURN) $(TACT) $(FIT) $(FUSED) $(HELD) $(XCHG)

$(STAMP): tools/setup.sh requirements.txt
	bash tools/setup.sh
	touch $@

# The SWI-Prolog foreign library on libzmq (bridge/c/zmq4pl.c).
$(LIB): bridge/c/zmq4pl.c common/_shortest.h common/_ryu_tables.h $(STAMP)
	mkdir -p bridge/lib
	cc -O2 -g -Wall -Wextra -fPIC -shared -o $@ bridge/c/zmq4pl.c \
	  -I"$$(swipl --dump-runtime-variables | sed -n 's/^PLBASE="\(.*\)";/\1/p')/include" \
	  $$(pkg-config --cflags --libs libzmq)

$(PLANT): sim/_plant.c sim/_rk4.h $(STAMP)
	cc -O2 -g -Wall -Wextra -ffp-contract=off -fPIC -shared -o $@ sim/_plant.c -I"$(PYINC)"

$(WORLD): sim/_world.c sim/_world_api.h sim/_rk4.h common/_capi.h common/_dictlayout.h common/_dictkeys.h common/_pymath.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -ffp-contract=off -fPIC -shared -o $@ sim/_world.c -I"$(PYINC)"

$(SCHEMACHECK): bridge/_schemacheck.c bridge/_schemacheck_api.h $(DICTWALK) $(STAMP)
	cc -O2 -g -Wall -Wextra -fPIC -shared -o $@ bridge/_schemacheck.c -I"$(PYINC)"

$(ZMQIO): bridge/_zmqio.c bridge/_zmqio_api.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fPIC -shared -o $@ bridge/_zmqio.c -I"$(PYINC)" -ldl

$(ONEWAY): bridge/_oneway.c bridge/_zmqio_api.h bridge/_service_capi.h common/_attrcache.h common/_dictlayout.h common/_dictkeys.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fPIC -shared -o $@ bridge/_oneway.c -I"$(PYINC)"

$(REQREP): bridge/_reqrep.c bridge/_zmqio_api.h bridge/_service_capi.h common/_attrcache.h common/_dictlayout.h common/_dictkeys.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fPIC -shared -o $@ bridge/_reqrep.c -I"$(PYINC)"

$(RINGTICK): sim/_ringtick.c sim/_csvrow_api.h sim/_steptail.h sim/_worldcall.h sim/_world_api.h sim/_worldtime.h common/_capi.h common/_attrcache.h common/_dictlayout.h common/_dictkeys.h $(DICTWALK) $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fPIC -shared -o $@ sim/_ringtick.c -I"$(PYINC)"

$(CSVROW): sim/_csvrow.cc sim/_csvrow_api.h $(DICTWALK) common/_shortest.h common/_ryu_tables.h $(STAMP)
	c++ -O2 -g -Wall -Wextra -std=c++17 -fPIC -shared -o $@ sim/_csvrow.cc -I"$(PYINC)"

$(PREDICTOR): execution/_predictor.c common/_capi.h common/_pymath.h $(STAMP)
	cc -O2 -g -Wall -Wextra -fno-fast-math -ffp-contract=off -fPIC -shared -o $@ execution/_predictor.c -I"$(PYINC)" -lm

$(LAW): execution/_law.c common/_capi.h $(STAMP)
	cc -O2 -g -Wall -Wextra -fno-fast-math -ffp-contract=off -fPIC -shared -o $@ execution/_law.c -I"$(PYINC)" -lm

$(XTURN): execution/_ringturn.c bridge/_service_capi.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fPIC -shared -o $@ execution/_ringturn.c -I"$(PYINC)"

$(TACT): tactical/_tact.c tactical/_sample_api.h tactical/_path.h common/_capi.h common/_pymath.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fno-fast-math -ffp-contract=off -fPIC -shared -o $@ tactical/_tact.c -I"$(PYINC)" -lm

$(FUSED): engine/_fused.c engine/_inproc_capi.h tactical/_navkey.h sim/_worldtime.h sim/_worldcall.h sim/_world_api.h common/_attrcache.h common/_dictlayout.h common/_dictkeys.h bridge/_schemacheck_api.h $(DICTWALK) common/_capi.h sim/_csvrow_api.h sim/_steptail.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fno-fast-math -ffp-contract=off -fPIC -shared -o $@ engine/_fused.c -I"$(PYINC)" -lm

$(HELD): engine/_held.c engine/_inproc_capi.h common/_attrcache.h common/_dictlayout.h common/_dictkeys.h common/_capi.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fno-fast-math -ffp-contract=off -fPIC -shared -o $@ engine/_held.c -I"$(PYINC)" -lm

$(FIT): tactical/_fit.c tactical/_sample_api.h tactical/_path.h common/_capi.h common/_pymath.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fno-fast-math -ffp-contract=off -fPIC -shared -o $@ tactical/_fit.c -I"$(PYINC)" -lm

$(XCHG): tactical/_xchg.c bridge/_service_capi.h common/_attrcache.h common/_dictlayout.h common/_dictkeys.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fPIC -shared -o $@ tactical/_xchg.c -I"$(PYINC)"

$(TTURN): tactical/_ringturn.c tactical/_navkey.h bridge/_service_capi.h common/_attrcache.h common/_dictlayout.h common/_dictkeys.h $(STAMP)
	cc -O2 -g -Wall -Wextra -std=c99 -fPIC -shared -o $@ tactical/_ringturn.c -I"$(PYINC)"

lib: $(LIB) $(PLANT) $(WORLD) $(SCHEMACHECK) $(ZMQIO) $(ONEWAY) $(REQREP) $(CSVROW) $(RINGTICK) $(PREDICTOR) $(LAW) $(XTURN) $(TTURN) $(TACT) $(FIT) $(FUSED) $(HELD) $(XCHG)

# Everything: the plunit suites and every Python test (pyproject.toml
# configures pytest: markers, per-test timeout). tests/shards.py runs the
# plunit suites and SHARDS pytest processes at once, each with its share of
# the tests, and prints their outputs one after the other; SHARDS=1: one
# pytest process (and the plunit suites beside it).
SHARDS  ?= 2
test: setup
	$(PY) tests/shards.py --shards $(SHARDS) --prolog tests

# The unit tiers: the plunit suites and the Python tests that start no
# process (marker `process`, pyproject.toml). One pytest process: these
# tests only compute, and a second process would only add its start-up.
test-fast: setup test-prolog test-python-fast

test-prolog: setup
	swipl -q tests/prolog/run_all.pl

test-python: setup
	$(PY) tests/shards.py --shards $(SHARDS) tests

test-python-fast: setup
	$(PY) -m pytest -q -m "not process" tests

mission: setup
	$(PY) -m tools.mission --mission $(MISSION) --scenario $(SCENARIO) \
	  --seed $(SEED) --mode $(MODE) --warp $(WARP) --cpu $(CPU) --transport $(TRANSPORT) \
	  $(foreach s,$(SET),--set '$(s)') $(if $(filter 1 yes true,$(PAPER)),--paper) \
	  $(if $(filter-out 0 no,$(VIEW)),--view) $(if $(ENGINE),--engine $(ENGINE))

console: setup
	$(PY) -m tools.console --scenario $(SCENARIO) --seed $(SEED) --warp $(WARP) $(foreach s,$(SET),--set '$(s)') \
	  $(if $(filter-out 0 no,$(VIEW)),--view)

# the web view of a finished (or half-written) run folder: make replay RUN=runs/<folder>
replay: setup
	$(PY) -m view.server replay $(RUN)

bench: setup
	$(PY) -m tools.bench $(BENCH)

regress: setup
	$(PY) -m tools.regress $(if $(WORKERS),--workers $(WORKERS)) $(if $(ENGINE),--engine $(ENGINE)) $(foreach m,$(PATHS),--paths $(m))

campaign: setup
	$(PY) -m tools.campaign $(SPEC) $(if $(ADDRESS),--address $(ADDRESS)) $(if $(WORKERS),--workers $(WORKERS)) \
	  $(if $(ENGINE),--engine $(ENGINE))

envelope: setup
	$(PY) -m tools.envelope --n $(N) --seed $(ENV_SEED) --poses $(POSES) $(foreach s,$(SCENARIOS),--scenario $(s)) \
	  $(if $(WORKERS),--workers $(WORKERS)) $(if $(ENGINE),--engine $(ENGINE))

clean:
	rm -rf bridge/lib $(PLANT) $(WORLD) $(SCHEMACHECK) $(ZMQIO) $(ONEWAY) $(REQREP) $(CSVROW) $(RINGTICK) $(PREDICTOR) $(LAW) $(XTURN) $(TTURN) $(TACT) $(FIT) $(FUSED) $(HELD) $(XCHG) runs .pytest_cache
