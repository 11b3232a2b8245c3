/*  The executive: the mission's phase machine, as a pure step.

    executive_step(+State0, +Event, -State, -Directive, -Logs) takes one
    event dict from the tactical level and gives the next directive dict
    and the log records of what happened.  It does no input/output: the
    transport and the logging are the driver's (strategic/driver.pl), so
    the whole machine is testable with synthetic event dicts.

    Limits run on simulated time: the t of the events.
*/

:- module(executive,
          [ executive_init/2,           % +Mission, -State
            executive_step/5,           % +State0, +Event, -State, -Directive, -Logs
            executive_stop/5,           % +State0, +T, -State, -Directive, -Logs
            executive_initial_directive/2, % +State, -Directive
            executive_finished/1,       % +State
            executive_running/1,        % +State
            executive_outcome/2,        % +State, -Outcome
            executive_parameter/2,      % ?Name, ?Value
            event_kind/1                % ?Kind
          ]).
:- use_module(library(error)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(completion).
:- use_module(mission).

% Arithmetic compiled to virtual-machine instructions rather than calls of
% is/2 and the comparisons: they run on every event.  The flag holds for
% this file only; the results are the same (the same C functions, in the
% same order).
:- set_prolog_flag(optimise, true).

/** <module> Mission executive (phase machine)

State is a dict exec{...} with these keys:

  - mission: the validated mission (mission:validate_mission/3)
  - stage: waiting (before the `started` event), phase (running a
    phase), surfacing, safe (the failure safe state), ending (end
    directive sent), done (the `ended` event arrived)
  - phase: the current phase name (a terminal once the mission ended)
  - phase_def: the mission's phase dict of `phase` while a phase of the
    mission is in force (mission:mission_phase/3 of it, looked up once
    when the phase is entered rather than at every event), else none
  - entered: simulated time the phase was entered (s)
  - t: the executive's clock, the latest event time seen (s; a fix's t
    is its detection time and may be earlier); start_t: of `started`
  - depth: depth in force (m, the last dive depth; 0.0 before any dive)
  - setpoint: sp(X_com, Y_com, Psi_com) of the last hold (m, m, rad)
  - dwell: consecutive fixes inside the eq 27 thresholds
  - last_fix: the last fix event dict, or none
  - sigma: eq 27 sigma{x,y,psi} at the last fix of this phase, or none
  - best, progress_t: the best no_progress measure of this phase
    (completion:progress_measure/3; `inf` before the first fix) and the
    time it last improved; best_sigma: the sigma of that fix, or none
  - why: the cause of a failure when it is more specific than the phase
    outcome (a contact: "contact: east wall at 35.06 s (head)"), or none
  - stage_deadline: end of the surfacing or safe stage (s), or none
  - history: the Phase-Outcome pairs so far, oldest first
  - outcome: running, success or failure; cause: a string

A Directive is a dict for the `directive` message with every field:
_{type: directive, action: A, 'X_com': X, 'Y_com': Y, psi_com: Psi,
depth_com: D, wake_at: W, phase: P, sigma_o_x: Sx, sigma_o_y: Sy,
sigma_o_psi: Sp, w_e: We, w_edot: Wd} (floats; W = -1.0 when nothing is
pending; P the phase name as a string, "" before the start; Sx .. Wd the
eq 27 completion of the phase in force, the mission's outside a phase), or
the atom `none` once the mission is done (nothing more is sent).

Logs is a list of dicts, each with key `event`: phase_enter (t, phase,
and for pose/station phases the eq 27 completion in force: sigma_o{x,y,psi},
w_e, w_edot, dwell_required),
phase_exit (t, phase, outcome, and for pose/station phases the eq 27
record: sigma and the sonar position X_v, Y_v of the last fix, `null`
when none, the thresholds sigma_o{x,y,psi}, the consecutive fixes inside
them `dwell` against `dwell_required`, and `best_sigma`, the sigma of the
fix that was best by the no_progress measure, `null` when none), fault (t,
phase, detail), contact (t, phase, body, obstacle, speed_m_s, impulse_N_s,
detail; `routed`: contact, fault, or logged when contacts are allowed or
the mission is already ending), safe_state (t, stage:
surface|safe|end), mission_end (t, outcome, cause).

Contacts: a `contact` event (the world touched a wall or the cylinder) in a
phase ends it with the outcome `contact` when the phase routes it, else
with `fault` (the fault path); the failure's cause is then "contact:
OBSTACLE at T s (BODY)".  When the mission dict has contacts: allowed
(run.pl --contacts allowed, the scenario's tank.contacts) a contact is only
logged.
*/

%!  executive_parameter(?Name, ?Value) is nondet.
%
%   Tunables of the executive:
%
%     - safe_dwell_s (1.0): simulated seconds the failure safe state holds
%       every thruster off (directive safe) before the end directive.
%     - progress_min_improvement (0.01): a fix improves the no_progress
%       measure when it is below (1 - this) times the best so far.

executive_parameter(safe_dwell_s, 1.0).
executive_parameter(progress_min_improvement, 0.01).

%!  event_kind(?Kind) is nondet.
%
%   The event kinds the tactical level sends (bridge/schema.json).

event_kind(started).
event_kind(depth_reached).
event_kind(target_found).
event_kind(fix).
event_kind(target_lost).
event_kind(reacquired).
event_kind(timer).
event_kind(fault).
event_kind(contact).
event_kind(surfaced).
event_kind(ended).
event_kind(heartbeat).

%!  executive_init(+Mission, -State) is det.
%
%   State is the executive before the mission started (stage waiting).

executive_init(Mission, State) :-
    must_be(dict, Mission),
    State = exec{mission: Mission, stage: waiting, phase: none, phase_def: none,
                 entered: 0.0, t: 0.0, start_t: 0.0, depth: 0.0,
                 setpoint: sp(0.0, 0.0, 0.0), dwell: 0, last_fix: none,
                 sigma: none, best: inf, best_sigma: none, progress_t: 0.0,
                 stage_deadline: none, history: [], outcome: running,
                 cause: "", surfaced: false, why: none}.

%!  executive_initial_directive(+State, -Directive) is det.
%
%   The first directive the driver sends: idle, no timer.

executive_initial_directive(State, D) :-
    directive(State, idle, D).

%!  executive_finished(+State) is semidet.
%
%   True once the `ended` event has been processed: nothing more to send.

executive_finished(State) :-
    get_dict(stage, State, done).

%!  executive_running(+State) is semidet.
%
%   True while the mission has not reached a terminal (stage waiting or
%   phase): a stop request is then meaningful.

executive_running(State) :-
    get_dict(stage, State, Stage),
    memberchk(Stage, [waiting, phase]).

%!  executive_outcome(+State, -Outcome) is det.
%
%   Outcome is `running`, `success` or failure(Cause) (Cause a string).

executive_outcome(State, Outcome) :-
    (   State.outcome == failure
    ->  Outcome = failure(State.cause)
    ;   Outcome = State.outcome
    ).

%!  executive_step(+State0, +Event:dict, -State, -Directive, -Logs:list) is det.
%
%   Process one event from the tactical level.  Event must have kind (an
%   event_kind/1) and t (s); a fix event also X_v, Y_v, Xdot, Ydot, psi,
%   r.  Raises type_error or domain_error naming the bad field.

executive_step(S0, Ev, S, D, Logs) :-
    must_be(dict, Ev),
    event_field(Ev, kind, K0),
    event_field(Ev, t, T0),
    (   atom(K0) -> K = K0
    ;   string(K0) -> atom_string(K, K0)
    ;   type_error(atom, kind=K0)
    ),
    (   event_kind(K) -> true ; domain_error(event_kind, K) ),
    (   number(T0) -> true ; type_error(number, t=T0) ),
    % The clock is the latest event time seen: a fix carries its detection
    % time T (the central ping's, eq 19), which may lie before the time of
    % an event already processed.
    % (the state's keys, all set by executive_init/2, are read with
    % get_dict/3 and :</2 and written with put_dict/3,4 on the path every
    % event takes, rather than by the functional notation's ./3)
    (   is_dict(S0), _{stage: Stage0, t: T10} :< S0
    ->  Stage = Stage0, T1 = T10
    ;   Stage = S0.stage,               % not a state: ./3's error
        ( Stage == waiting -> true ; T1 = S0.t )
    ),
    (   Stage == waiting -> T is float(T0) ; T is max(T1, float(T0)) ),
    (   K == surfaced
    ->  put_dict(_{t: T, surfaced: true}, S0, S1)
    ;   put_dict(t, S0, T, S1)
    ),
    step(Stage, K, Ev, S1, S, D, Logs).

event_field(Ev, Key, V) :-
    (   get_dict(Key, Ev, V) -> true ; existence_error(event_field, Key) ).

%!  executive_stop(+State0, +T, -State, -Directive, -Logs) is det.
%
%   A stop request (from the console) at simulated time T (s): the
%   current phase ends with outcome `abort` (routed as the mission says,
%   or to the failure safe state when abort is not routed).  Before the
%   start the mission goes straight to the failure safe state; once in a
%   terminal stage nothing changes.

executive_stop(S0, T0, S, D, Logs) :-
    must_be(number, T0),
    T is float(T0),
    S1 = S0.put(t, T),
    (   S1.stage == phase
    ->  transition(S1, abort, S, D, Logs)
    ;   S1.stage == waiting
    ->  S2 = S1.put(_{history: [none-abort]}),
        enter_terminal(S2, failure, "abort before start", S, D, Logs)
    ;   S = S1,
        idle(S, D),
        Logs = []
    ).

                 /*******************************
                 *             STAGES           *
                 *******************************/

%   step(+Stage, +Kind, +Event, +S0, -S, -D, -Logs)

step(done, _, _, S, S, none, []) :- !.
step(Stage, contact, Ev, S0, S, D, [L]) :-
    Stage \== phase, !,                 % before the start, or the mission is ending: logged
    contact_log(S0, Ev, logged, L),
    S = S0,
    (   Stage == ending -> directive(S, end, D)
    ;   Stage == safe -> directive(S, safe, D)
    ;   idle(S, D)
    ).
step(_, ended, _, S0, S, none, Logs) :-
    S0.stage \== ending, !,
    (   S0.outcome \== running             % already in a terminal: keep its cause
    ->  S1 = S0
    ;   S1 = S0.put(_{outcome: failure,
                      cause: "ended by the tactical level before the mission's end"})
    ),
    S = S1.put(stage, done),
    mission_end_log(S, L),
    Logs = [L].
step(ending, ended, _, S0, S, none, [L]) :- !,
    S = S0.put(stage, done),
    mission_end_log(S, L).
step(ending, _, _, S, S, D, []) :- !,
    directive(S, end, D).
step(waiting, started, _, S0, S, D, Logs) :- !,
    S1 = S0.put(start_t, S0.t),
    S1.mission.initial = Init,
    enter(S1, Init, S, D, Logs).
step(waiting, fault, Ev, S0, S, D, [F|Logs]) :- !,
    fault_log(S0, Ev, F),
    S1 = S0.put(history, [none-fault]),
    enter_terminal(S1, failure, "fault before start", S, D, Logs).
step(waiting, _, _, S, S, D, []) :- !,
    idle(S, D).
step(surfacing, K, Ev, S0, S, D, Logs) :- !,
    (   K == fault
    ->  fault_log(S0, Ev, F), Logs = [F|Logs1], to_safe(S0, S, D, Logs1)
    ;   ( K == surfaced ; S0.t >= S0.stage_deadline )
    ->  to_safe(S0, S, D, Logs)
    ;   S = S0, idle(S, D), Logs = []
    ).
step(safe, _, _, S0, S, D, Logs) :- !,
    (   S0.t >= S0.stage_deadline
    ->  S = S0.put(_{stage: ending, stage_deadline: none}),
        directive(S, end, D),
        Logs = [_{event: safe_state, t: S0.t, stage: end}]
    ;   S = S0, directive(S, safe, D), Logs = []
    ).
step(phase, K, Ev, S0, S, D, Logs) :-
    (   due_deadline(S0, Kind)
    ->  deadline_outcome(Kind, S0, S, D, Logs)
    ;   phase_event(K, Ev, S0, S, D, Logs)
    ).

to_safe(S0, S, D, [_{event: safe_state, t: S0.t, stage: safe}]) :-
    executive_parameter(safe_dwell_s, Dw),
    Dl is S0.t + Dw,
    S = S0.put(_{stage: safe, stage_deadline: Dl}),
    directive(S, safe, D).

                 /*******************************
                 *         PHASE EVENTS         *
                 *******************************/

phase_event(K, Ev, S0, S, D, Logs) :-
    current_phase(S0, Ph),
    get_dict(command, Ph, Cmd),
    command_kind(Cmd, CK),
    phase_event(K, CK, Ev, S0, S, D, Logs).

%   phase_event(+Kind, +CommandKind, +Event, +S0, -S, -D, -Logs)
phase_event(fault, _, Ev, S0, S, D, [F|Logs]) :- !,
    fault_log(S0, Ev, F),
    transition(S0, fault, S, D, Logs).
phase_event(contact, _, Ev, S0, S, D, [L|Logs]) :- !,
    (   get_dict(contacts, S0.mission, allowed)
    ->  contact_log(S0, Ev, logged, L), S = S0, idle(S, D), Logs = []
    ;   current_phase(S0, Ph),
        (   memberchk(contact-_, Ph.successors) -> Outcome = contact ; Outcome = fault ),
        contact_log(S0, Ev, Outcome, L),
        (   S0.why == none
        ->  contact_cause(L, Why), S1 = S0.put(why, Why)
        ;   S1 = S0
        ),
        transition(S1, Outcome, S, D, Logs)
    ).
phase_event(depth_reached, dive, _, S0, S, D, Logs) :- !,
    transition(S0, reached, S, D, Logs).
phase_event(target_found, sweep, _, S0, S, D, Logs) :- !,
    transition(S0, target_found, S, D, Logs).
phase_event(surfaced, surface, _, S0, S, D, Logs) :- !,
    transition(S0, reached, S, D, Logs).
phase_event(target_lost, CK, _, S0, S, D, Logs) :-
    memberchk(CK, [pose, station]), !,
    transition(S0, target_lost, S, D, Logs).
phase_event(fix, CK, Ev, S0, S, D, Logs) :-
    memberchk(CK, [pose, station]),
    get_dict(t, Ev, Tf),
    (   _{entered: Entered0, dwell: Dwell00, best: Best00, t: T0, progress_t: PT00,
          best_sigma: BestSigma00} :< S0
    ->  Entered = Entered0, Dwell0 = Dwell00, Best0 = Best00, T = T0, PT0 = PT00,
        BestSigma0 = BestSigma00
    ;   Entered = S0.entered, Dwell0 = S0.dwell, Best0 = S0.best,  % ./3's error
        T = S0.t, PT0 = S0.progress_t, BestSigma0 = S0.best_sigma
    ),
    Tf >= Entered, !,                   % detected while this phase was on
    current_phase(S0, Ph),
    (   _{command: Cmd0, completion: C0} :< Ph
    ->  Cmd = Cmd0, C = C0
    ;   Cmd = Ph.command, C = Ph.completion
    ),
    pose_of(Cmd, Pose),
    pose_sigma(Pose, Ev, C, Sigma),                     % eq 27
    completion_update(C, Sigma, Dwell0, Dwell, Reached),
    progress_measure(Sigma, C, M),
    executive_parameter(progress_min_improvement, Imp),
    (   ( Best0 == inf ; M < Best0*(1 - Imp) )
    ->  Best = M, PT = T, BestSigma = Sigma
    ;   Best = Best0, PT = PT0, BestSigma = BestSigma0
    ),
    put_dict(_{last_fix: Ev, sigma: Sigma, dwell: Dwell,
               best: Best, progress_t: PT, best_sigma: BestSigma}, S0, S1),
    (   Reached == true, CK == pose
    ->  transition(S1, reached, S, D, Logs)
    ;   S = S1, idle(S, D), Logs = []
    ).
phase_event(fix, _, Ev, S0, S, D, []) :- !,     % other phases; stale fixes
    put_dict(last_fix, S0, Ev, S),
    idle(S, D).
phase_event(_, _, _, S, S, D, []) :-     % heartbeat, timer, reacquired, ...
    idle(S, D).

pose_of(pose(X, Y, P), pose(X, Y, P)).
pose_of(station(X, Y, P, _), pose(X, Y, P)).

command_kind(C, K) :- ( atom(C) -> K = C ; functor(C, K, _) ).

%   current_phase(+S, -Ph): the mission's phase in force; fails before the
%   start and once a terminal is entered (as mission_phase/3 of the phase
%   name then does)
current_phase(S, Ph) :-
    get_dict(phase_def, S, Ph),
    Ph \== none.

                 /*******************************
                 *          DEADLINES           *
                 *******************************/

%   deadlines(+State, -Pairs): Kind-Time of every pending deadline, in the
%   priority order used for ties: budget, timeout, no_progress, reached.
%   (They are needed for the due deadline and for the directive's wake_at:
%   the list is built by one clause per kind, each adding at most one
%   pair, rather than by findall/3, which copied every answer; the keys
%   are read with get_dict/3 and :</2, one builtin call each, rather than
%   the functional notation's ./3.)
deadlines(S, Ds) :-
    get_dict(stage, S, Stage),
    (   Stage == phase
    ->  current_phase(S, Ph),
        budget_deadline(S, Ds, Ds1),
        timeout_deadline(S, Ph, Ds1, Ds2),
        no_progress_deadline(S, Ph, Ds2, Ds3),
        reached_deadline(S, Ph, Ds3, [])
    ;   memberchk(Stage, [surfacing, safe]),
        get_dict(stage_deadline, S, Dl), Dl \== none
    ->  Ds = [stage-Dl]
    ;   Ds = []
    ).

budget_deadline(S, Ds0, Ds) :-
    (   _{mission: M, start_t: T0} :< S,
        get_dict(budget, M, B), B \== none
    ->  T is T0 + B,
        Ds0 = [budget-T|Ds]
    ;   Ds0 = Ds
    ).

timeout_deadline(S, Ph, Ds0, Ds) :-
    (   get_dict(options, Ph, Os),
        memberchk(time_limit(L), Os),
        get_dict(entered, S, E)
    ->  T is E + L,
        Ds0 = [timeout-T|Ds]
    ;   Ds0 = Ds
    ).

no_progress_deadline(S, Ph, Ds0, Ds) :-
    (   get_dict(options, Ph, Os),
        memberchk(no_progress(L), Os),
        get_dict(progress_t, S, P0)
    ->  T is P0 + L,
        Ds0 = [no_progress-T|Ds]
    ;   Ds0 = Ds
    ).

reached_deadline(S, Ph, Ds0, Ds) :-
    (   get_dict(command, Ph, Cmd),
        (   Cmd = station(_, _, _, Dur)
        ->  true
        ;   Cmd = wait(Dur)
        ),
        get_dict(entered, S, E)
    ->  T is E + Dur,
        Ds0 = [reached-T|Ds]
    ;   Ds0 = Ds
    ).

%   due_deadline(+S, -Kind): the earliest deadline that has passed (ties
%   by the priority order of deadlines/2).
due_deadline(S, Kind) :-
    deadlines(S, Ds),
    get_dict(t, S, Now),
    earliest_due(Ds, Now, none-inf, Kind-_),
    Kind \== none.

%   earliest_due(+Pairs, +Now, +Best0, -Best): the first Kind-Time of Pairs
%   with Now >= Time whose Time is below every earlier one's (none-inf when
%   none is due).  A plain recursion, not include/3 and foldl/4 with
%   lambdas: library(yall) copies a lambda term at every call, here with
%   the state (and the whole mission) it names.
earliest_due([], _, Best, Best).
earliest_due([K-T|Ds], Now, K0-T0, Best) :-
    (   Now >= T, T < T0
    ->  earliest_due(Ds, Now, K-T, Best)
    ;   earliest_due(Ds, Now, K0-T0, Best)
    ).

deadline_outcome(budget, S0, S, D, [Exit|Logs]) :- !,
    exit_log(S0, timeout, Exit0),
    Exit = Exit0.put(detail, "mission budget"),
    S1 = S0.put(history, [S0.phase-timeout|S0.history]),
    enter_terminal(S1, failure, "budget: mission budget exhausted", S, D, Logs).
deadline_outcome(Kind, S0, S, D, Logs) :-
    transition(S0, Kind, S, D, Logs).

wake_at(S, W) :-
    deadlines(S, Ds),
    (   Ds == []
    ->  W = -1.0
    ;   pairs_values_(Ds, Ts), min_list(Ts, W0), W is float(W0)
    ).

pairs_values_([], []).
pairs_values_([_-V|Ps], [V|Vs]) :- pairs_values_(Ps, Vs).

                 /*******************************
                 *         TRANSITIONS          *
                 *******************************/

%   transition(+S0, +Outcome, -S, -D, -Logs): the current phase ends with
%   Outcome.
transition(S0, Outcome, S, D, [Exit|Logs]) :-
    exit_log(S0, Outcome, Exit),
    current_phase(S0, Ph),
    History = [S0.phase-Outcome|S0.history],
    S1 = S0.put(history, History),
    (   memberchk(Outcome-Next, Ph.successors)
    ->  enter(S1, Next, S, D, Logs)
    ;   (   S1.why \== none
        ->  Cause = S1.why
        ;   format(string(Cause), "~w:~w (not routed)", [S0.phase, Outcome])
        ),
        enter_terminal(S1, failure, Cause, S, D, Logs)
    ).

enter(S0, Next, S, D, Logs) :-
    (   terminal(Next)
    ->  (   Next == failure, S0.why \== none
        ->  Cause = S0.why
        ;   cause(S0.history, Cause)
        ),
        enter_terminal(S0, Next, Cause, S, D, Logs)
    ;   enter_phase(S0, Next, S, D, Logs)
    ).

enter_phase(S0, Name, S, D, [Enter]) :-
    T = S0.t,
    mission_phase(S0.mission, Name, Ph),
    enter_log(T, Name, Ph, Enter),
    S1 = S0.put(_{stage: phase, phase: Name, phase_def: Ph, entered: T, dwell: 0,
                  sigma: none, best: inf, best_sigma: none, progress_t: T}),
    command_directive(Ph.command, S1, S, D).

command_directive(dive(Depth), S0, S, D) :-
    S = S0.put(_{depth: Depth, surfaced: false}),
    directive(S, dive, D).
command_directive(sweep, S0, S, D) :-
    S = S0.put(surfaced, false),
    directive(S, sweep, D).
command_directive(pose(X, Y, P), S0, S, D) :-
    S = S0.put(_{setpoint: sp(X, Y, P), surfaced: false}),
    directive(S, hold, D).
command_directive(station(X, Y, P, _), S0, S, D) :-
    S = S0.put(_{setpoint: sp(X, Y, P), surfaced: false}),
    directive(S, hold, D).
command_directive(surface, S, S, D) :-
    directive(S, surface, D).
command_directive(wait(_), S, S, D) :-
    directive(S, idle, D).

enter_terminal(S0, success, Cause, S, D, [_{event: phase_enter, t: T, phase: success}]) :- !,
    T = S0.t,
    S = S0.put(_{stage: ending, phase: success, phase_def: none, outcome: success, cause: Cause,
                 stage_deadline: none}),
    directive(S, end, D).
enter_terminal(S0, failure, Cause, S, D,
               [ _{event: phase_enter, t: T, phase: failure} | Logs ]) :- !,
    T = S0.t,
    S1 = S0.put(_{phase: failure, phase_def: none, outcome: failure, cause: Cause}),
    (   S0.surfaced == true                 % already at the surface
    ->  to_safe(S1, S, D, Logs)
    ;   Dl is T + S0.mission.surface_time_limit,
        S = S1.put(_{stage: surfacing, stage_deadline: Dl}),
        directive(S, surface, D),
        Logs = [_{event: safe_state, t: T, stage: surface}]
    ).

%   cause(+HistoryNewestFirst, -Cause): "Phase:Outcome" of the first
%   off-nominal outcome of the mission, else of the last transition.
cause(History, Cause) :-
    reverse(History, Oldest),
    (   member(P-O, Oldest), \+ memberchk(O, [reached, target_found])
    ->  true
    ;   History = [P-O|_]
    ->  true
    ;   P = none, O = none
    ),
    format(string(Cause), "~w:~w", [P, O]).

                 /*******************************
                 *      DIRECTIVES AND LOGS     *
                 *******************************/

idle(S, D) :- directive(S, idle, D).

directive(S, Action, D) :-
    _{setpoint: sp(X, Y, P), depth: Depth0, phase: Name} :< S,
    (   surface_depth(S, Action)
    ->  Depth = 0.0
    ;   Depth = Depth0
    ),
    wake_at(S, W),
    (   Name == none -> Phase = "" ; atom_string(Name, Phase) ),
    directive_completion(S, C),
    _{sigma_x: Sx0, sigma_y: Sy0, sigma_psi: Sp0, w_e: We0, w_edot: Wd0} :< C,
    Sx is float(Sx0), Sy is float(Sy0), Sp is float(Sp0),
    We is float(We0), Wd is float(Wd0),
    D = _{type: directive, action: Action, 'X_com': X, 'Y_com': Y,
          psi_com: P, depth_com: Depth, wake_at: W, phase: Phase,
          sigma_o_x: Sx, sigma_o_y: Sy, sigma_o_psi: Sp, w_e: We, w_edot: Wd}.

%   the eq 27 completion the phase in force is judged by (the mission's
%   when no mission phase is in force); sent with every directive so that
%   the operator's view shows the mission's own thresholds
directive_completion(S, C) :-
    (   current_phase(S, Ph)
    ->  get_dict(completion, Ph, C)
    ;   C = S.mission.completion
    ).

%   the depth set-point is 0 when surfacing or in the safe state, also in
%   the idle directives that carry such a state on
surface_depth(_, Action) :- memberchk(Action, [surface, safe, end]), !.
surface_depth(S, _) :- get_dict(stage, S, St), memberchk(St, [surfacing, safe, ending, done]), !.
surface_depth(S, _) :-
    get_dict(stage, S, phase),
    current_phase(S, Ph),
    get_dict(command, Ph, surface).

%   enter_log(+T, +Name, +Phase, -Log): phase_enter, and for pose/station
%   phases the eq 27 completion in force (thresholds, weights, dwell)
enter_log(T, Name, Ph, Log) :-
    Base = _{event: phase_enter, t: T, phase: Name},
    (   command_kind(Ph.command, CK), memberchk(CK, [pose, station])
    ->  C = Ph.completion,
        Log = Base.put(_{sigma_o: _{x: C.sigma_x, y: C.sigma_y, psi: C.sigma_psi},
                         w_e: C.w_e, w_edot: C.w_edot, dwell_required: C.dwell})
    ;   Log = Base
    ).

exit_log(S, Outcome, Log) :-
    Base = _{event: phase_exit, t: S.t, phase: S.phase, outcome: Outcome},
    (   current_phase(S, Ph),
        command_kind(Ph.command, CK), memberchk(CK, [pose, station])
    ->  (   S.sigma = sigma{x: Sx, y: Sy, psi: Sp}
        ->  Sig = _{x: Sx, y: Sy, psi: Sp}
        ;   Sig = null
        ),
        (   S.last_fix \== none, S.sigma \== none
        ->  XV = S.last_fix.'X_v', YV = S.last_fix.'Y_v'
        ;   XV = null, YV = null
        ),
        (   S.best_sigma = sigma{x: Bx, y: By, psi: Bp}
        ->  Best = _{x: Bx, y: By, psi: Bp}
        ;   Best = null
        ),
        C = Ph.completion,
        Log = Base.put(_{sigma: Sig, 'X_v': XV, 'Y_v': YV,
                         sigma_o: _{x: C.sigma_x, y: C.sigma_y, psi: C.sigma_psi},
                         dwell: S.dwell, dwell_required: C.dwell,
                         best_sigma: Best})
    ;   Log = Base
    ).

%   contact_log(+S, +Event, +Routed, -Log): the contact record of events.jsonl;
%   the event's detail is "body=B obstacle=O speed_m_s=V impulse_N_s=J".
contact_log(S, Ev, Routed, Log) :-
    (   get_dict(detail, Ev, D0) -> text_to_string_(D0, Detail) ; Detail = "" ),
    split_string(Detail, " ", " ", Parts),
    foldl(detail_pair, Parts, _{}, KV),
    (   S.phase == none -> Phase = "" ; atom_string(S.phase, Phase) ),
    (   number(Ev.t) -> T is float(Ev.t) ; T = S.t ),
    Log0 = _{event: contact, t: T, phase: Phase, detail: Detail, routed: Routed},
    Log = Log0.put(KV).

detail_pair(Part, KV0, KV) :-
    (   split_string(Part, "=", "", [K, V0]),
        memberchk(K-Key, ["body"-body, "obstacle"-obstacle,
                          "speed_m_s"-speed_m_s, "impulse_N_s"-impulse_N_s])
    ->  (   memberchk(Key, [speed_m_s, impulse_N_s]), catch(number_string(V, V0), _, fail)
        ->  true
        ;   V = V0
        ),
        KV = KV0.put(Key, V)
    ;   KV = KV0
    ).

%   contact_cause(+ContactLog, -Cause): "contact: east wall at 35.06 s (head)"
contact_cause(L, Cause) :-
    (   get_dict(obstacle, L, O0) -> true ; O0 = "obstacle" ),
    split_string(O0, "_", "", Words), atomic_list_concat(Words, ' ', O),
    (   get_dict(body, L, B) -> format(string(BT), " (~w)", [B]) ; BT = "" ),
    format(string(Cause), "contact: ~w at ~w s~s", [O, L.t, BT]).

fault_log(S, Ev, _{event: fault, t: S.t, phase: S.phase, detail: Detail}) :-
    (   get_dict(detail, Ev, Detail0) -> text_to_string_(Detail0, Detail)
    ;   Detail = ""
    ).

text_to_string_(X, S) :- ( string(X) -> S = X ; format(string(S), "~w", [X]) ).

mission_end_log(S, _{event: mission_end, t: S.t, outcome: O, cause: S.cause}) :-
    (   S.outcome == success -> O = success ; O = failure ).
