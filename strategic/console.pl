/*  The interactive console of the strategic level (`make console`).

    The launcher starts the Python services in real time and then an
    ordinary swipl with this file loaded, with the environment

      PHOENIX_TACTICAL   endpoint of the tactical level (required)
      PHOENIX_RUN_DIR    run folder for events.jsonl (default: runs/console)
      PHOENIX_TANK       optional "Xmin,Xmax,Ymin,Ymax,SonarX" (m) for the
                         validator; default mission:default_tank/1

    ?- mission_start(five_pose).
    ?- current_phase(P), sigma(S).
    ?- vehicle_state(V).
    ?- mission_stop.
    ?- mission_outcome(O).
*/

:- module(console,
          [ mission_start/1,            % +FileOrName
            mission_start/2,            % +FileOrName, +Options
            mission_stop/0,
            mission_wait/1,             % -Outcome
            mission_outcome/1,          % -Outcome
            current_phase/1,            % -Phase
            last_fix/1,                 % -Dict
            sigma/1,                    % -Dict
            vehicle_state/1             % -Dict
          ]).
:- use_module(library(error)).
:- use_module(library(option)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(mission).
:- use_module(executive).
:- use_module(driver).
:- use_module(search_paths).
:- use_module(error_text).
:- use_module(tank).
:- use_module(phoenix(bridge/prolog/bridge_client)).

/** <module> Console: run a mission in a thread, query it from the prompt

The mission runs in its own thread (alias `phoenix_mission`) through
driver:run_mission/5; after every event it publishes the executive state,
which the predicates below read.  The mission thread checks for a stop
request at every event (the tactical level's heartbeats guarantee one at
least every 0.5 s).  vehicle_state/1 talks to the tactical level on the
calling thread's own socket (one socket per thread).
*/

:- dynamic
    published_state/1,              % executive state after the last event
    published_outcome/1,            % running | success | failure(Cause)
    stop_request/0.

:- thread_local console_client/1.

console_parameter(query_timeout_s, 2.0).    % wall s for a state_query reply

%!  mission_start(+FileOrName) is det.
%
%   mission_start/2 with no options.

mission_start(Spec) :-
    mission_start(Spec, []).

%!  mission_start(+FileOrName, +Options) is det.
%
%   Validate the mission (a file, or a name in missions/) and run it in
%   its own thread against the tactical level at $PHOENIX_TACTICAL,
%   logging to $PHOENIX_RUN_DIR/events.jsonl.  Options: tank(Tank)
%   overrides $PHOENIX_TANK and the default tank.  Raises
%   error(mission_invalid(File, Errors), _) on a bad mission (nothing
%   starts), permission_error(start, mission, Name) while another mission
%   runs, existence_error(environment_variable, 'PHOENIX_TACTICAL').

mission_start(Spec, Options) :-
    must_be(list, Options),
    (   mission_running(Running)
    ->  permission_error(start, mission, Running)
    ;   true
    ),
    endpoint(Endpoint),
    run_dir(Dir),
    (   option(tank(Tank), Options) -> true ; env_tank(Tank) ),
    mission_file(Spec, File),
    validate_mission(File, Tank, Mission),
    with_mutex(phoenix_console,
               ( retractall(published_state(_)),
                 retractall(published_outcome(_)),
                 retractall(stop_request),
                 executive_init(Mission, S0),
                 assertz(published_state(S0)),
                 assertz(published_outcome(running)) )),
    (   catch(thread_join(phoenix_mission, _), _, true) -> true ; true ),
    thread_create(mission_thread(Mission, Endpoint, Dir), _,
                  [alias(phoenix_mission)]),
    print_message(informational, format("mission ~w started (log: ~w/events.jsonl)",
                                        [Mission.name, Dir])).

mission_running(Name) :-
    published_outcome(running),
    published_state(S),
    Name = S.mission.name.

mission_thread(Mission, Endpoint, Dir) :-
    catch(run_mission(Mission, Endpoint, Dir,
                      [observer(publish), stop_requested(stop_request)],
                      Outcome0),
          E,
          ( error_text(E, Msg), Outcome0 = failure(Msg) )),
    (   Outcome0 = transport_error(Msg1) -> Outcome = failure(Msg1) ; Outcome = Outcome0 ),
    with_mutex(phoenix_console,
               ( retractall(published_outcome(_)),
                 assertz(published_outcome(Outcome)) )),
    format(user_error, "~nmission ~w ended: ~q~n", [Mission.name, Outcome]).

publish(State) :-
    with_mutex(phoenix_console,
               ( retractall(published_state(_)),
                 assertz(published_state(State)) )).

%!  mission_stop is det.
%
%   Ask the running mission to stop: at its next event the current phase
%   ends with outcome `abort` (routed as the mission says, else the
%   failure safe state: surface, all thrusters off, end).  Raises
%   existence_error(mission, running) when no mission runs.

mission_stop :-
    (   published_outcome(running)
    ->  with_mutex(phoenix_console, ( retractall(stop_request), assertz(stop_request) ))
    ;   existence_error(mission, running)
    ).

%!  mission_wait(-Outcome) is det.
%
%   Wait for the mission thread to finish; Outcome as mission_outcome/1.

mission_wait(Outcome) :-
    (   catch(thread_join(phoenix_mission, _), error(existence_error(_, _), _), true)
    ->  true
    ;   true
    ),
    mission_outcome(Outcome).

%!  mission_outcome(-Outcome) is det.
%
%   Outcome is `running`, `success` or failure(Cause) (Cause a string; a
%   transport error is a failure too).  Raises existence_error(mission,
%   started) before the first mission_start/1.

mission_outcome(Outcome) :-
    (   published_outcome(O) -> Outcome = O ; existence_error(mission, started) ).

%!  current_phase(-Phase) is det.
%
%   Phase is the current phase of the mission (`none` before the start
%   event, success or failure once it reached a terminal).

current_phase(Phase) :-
    state(S),
    Phase = S.phase.

%!  last_fix(-Fix:dict) is semidet.
%
%   Fix is the last sonar fix event (t, X_v, Y_v, Xdot, Ydot, psi, r,
%   depth in SI units); fails when there was none yet.

last_fix(Fix) :-
    state(S),
    S.last_fix \== none,
    Fix = S.last_fix.

%!  sigma(-Sigma:dict) is semidet.
%
%   Sigma = sigma{x: Sx, y: Sy, psi: Spsi}: the eq 27 values (m, m, rad)
%   at the last fix of the current pose or station phase; fails when
%   there is none (no fix yet in this phase, or not a pose phase).

sigma(Sigma) :-
    state(S),
    S.sigma \== none,
    Sigma = S.sigma.

state(S) :-
    (   published_state(S0) -> S = S0 ; existence_error(mission, started) ).

%!  vehicle_state(-State:dict) is det.
%
%   Ask the tactical level for the latest vehicle state (a `state_query`
%   message, answered with a `state` dict: t, action, sonar_mode, X_hat,
%   Y_hat, psi, r, depth, X_v, Y_v, last_fix_t, fixes, fault).  Each
%   calling thread uses its own socket, opened on first use.  Raises the
%   bridge's errors (bridge_timeout/2) when the tactical level does not
%   answer.

vehicle_state(State) :-
    client(C),
    bridge_request(C, _{type: state_query}, State).

client(C) :-
    (   console_client(C0)
    ->  C = C0
    ;   endpoint(Ep),
        console_parameter(query_timeout_s, T),
        bridge_open(Ep, C, [timeout(T), retries(1)]),
        assertz(console_client(C))
    ).

endpoint(Ep) :-
    (   getenv('PHOENIX_TACTICAL', Ep), Ep \== ''
    ->  true
    ;   existence_error(environment_variable, 'PHOENIX_TACTICAL')
    ).

run_dir(Dir) :-
    (   getenv('PHOENIX_RUN_DIR', Dir), Dir \== ''
    ->  true
    ;   Dir = 'runs/console'
    ).

env_tank(Tank) :-
    (   getenv('PHOENIX_TANK', S), S \== ''
    ->  tank_string(S, Tank)
    ;   default_tank(Tank)
    ).
