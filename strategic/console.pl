/*  The interactive console of the strategic level (`make console`).

    tools/console.py starts an ordinary swipl with this file loaded and
    the environment

      PHOENIX_CONSOLE    endpoint of tools/console.py's run service: each
                         mission_start/1 asks it for a fresh run (run
                         folder, world, execution and tactical levels, the
                         world's clock from 0) and each mission's end has
                         it stop that run and write summary.json and the
                         figures
      PHOENIX_TANK       optional "Xmin,Xmax,Ymin,Ymax,SonarX" (m) for the
                         validator; default mission:default_tank/1

    Without PHOENIX_CONSOLE the console drives the services that are
    already running (the tests do):

      PHOENIX_TACTICAL   endpoint of the tactical level
      PHOENIX_RUN_DIR    run folder for events.jsonl (default: runs/console)

    ?- mission_start(five_pose).
    ?- current_phase(P), sigma(S).
    ?- vehicle_state(V).
    ?- mission_stop.
    ?- mission_outcome(O).
*/

:- module(console,
          [ console_init/0,             % banner; one-line errors at the prompt
            phoenix_help/0,             % the console's predicates and modes
            mission_start/1,            % +FileOrName
            mission_start/2,            % +FileOrName, +Options
            mission_stop/0,
            mission_wait/1,             % -Outcome
            mission_outcome/1,          % -Outcome
            current_phase/1,            % -Phase
            last_fix/1,                 % -Dict
            sigma/1,                    % -Dict
            vehicle_state/1,            % -Dict
            current_run/2               % -TacticalEndpoint, -RunDir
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

Each mission runs in its own thread (alias `phoenix_mission`) through
driver:run_mission/5, against a run of its own (see PHOENIX_CONSOLE
above), so its phase timers and budget count from its mission_start/1
and any number of missions can run one after another; after every event
it publishes the executive state, which the predicates below read.  The mission thread checks for a stop
request at every event (the tactical level's heartbeats guarantee one at
least every 0.5 s).  vehicle_state/1 talks to the tactical level on the
calling thread's own socket (one socket per thread).
*/

:- dynamic
    published_state/1,              % executive state after the last event
    published_outcome/1,            % running | success | failure(Cause)
    current_run/2,                  % Endpoint, RunDir of the last mission
    stop_request/0.

:- thread_local console_client/2.   % Endpoint, Client

%   console_parameter(?Name, ?Value): wall s for a state_query reply; for
%   the run service to start a run; for it to stop one and write its
%   summary.json and figures.
console_parameter(query_timeout_s, 2.0).
console_parameter(run_start_timeout_s, 60.0).
console_parameter(run_end_timeout_s, 180.0).

%!  console_init is det.
%
%   What `make console` calls before the prompt: print the banner and
%   make errors at the prompt one-line messages (no backtrace).

console_init :-
    asserta(one_line_errors),
    banner_lines(Lines),
    forall(member(L, Lines), format(user_error, "~s~n", [L])).

:- dynamic one_line_errors/0.

banner_lines([
    "Phoenix console: one mission at a time, each a fresh run from the scenario's start.",
    "  ?- mission_start(five_pose).   ?- current_phase(P), sigma(S).   ?- vehicle_state(V).",
    "  ?- mission_stop.   ?- mission_wait(O).   ?- phoenix_help.   ?- halt.  (ends every service)"]).

%!  phoenix_help is det.
%
%   Print the console's predicates with their modes.

phoenix_help :-
    forall(help_line(Head, Text), format("  ~w~t~34|~s~n", [Head, Text])).

help_line('mission_start(+NameOrFile)', "validate and start a mission (a name in missions/ or a .pl file) in a new run").
help_line('mission_start(+M, +Options)', "the same; Options: tank(tank(Xmin,Xmax,Ymin,Ymax,SonarX))").
help_line('mission_stop', "abort the running mission (safe state: surface, thrusters off)").
help_line('mission_wait(-Outcome)', "wait for the mission to end (and its summary.json and figures)").
help_line('mission_outcome(-Outcome)', "running, success or failure(Cause)").
help_line('current_phase(-Phase)', "current phase (none before the start; success/failure at the end)").
help_line('last_fix(-Fix)', "the last sonar fix (t, X_v, Y_v, Xdot, Ydot, psi, r, depth; SI)").
help_line('sigma(-Sigma)', "eq 27 sigma{x,y,psi} (m, m, rad) at the last fix of this pose phase").
help_line('vehicle_state(-State)', "the tactical level's latest state (while a mission runs)").
help_line('current_run(-Endpoint, -RunDir)', "the last mission's tactical endpoint and run folder").
help_line('phoenix_help', "this list").
help_line('halt', "leave; every service is stopped").

% At the prompt (console_init/0 done), an uncaught error is printed as its
% message alone: the backtrace library(prolog_stack) adds is dropped.
:- multifile user:message_hook/3.
user:message_hook(Term, error, _) :-
    one_line_errors,
    nonvar(Term), Term = error(Formal, Ctx),
    nonvar(Ctx), Ctx = context(Stack, Msg),
    nonvar(Stack), Stack = prolog_stack(_), !,
    print_message(error, error(Formal, context(_, Msg))).

:- multifile prolog:error_message//1.
prolog:error_message(existence_error(mission, running)) -->
    [ 'no mission is running (mission_start/1 starts one)' ].
prolog:error_message(existence_error(mission, started)) -->
    [ 'no mission was started yet (mission_start/1 starts one)' ].
prolog:error_message(existence_error(mission, Spec)) -->
    [ 'no mission ~w: neither a file nor a name in missions/'-[Spec] ].
prolog:error_message(existence_error(mission_run, vehicle_state)) -->
    [ 'no run: vehicle_state/1 answers while a mission runs' ].
prolog:error_message(permission_error(start, mission, Name)) -->
    [ 'mission ~w is running: mission_stop/0 or mission_wait/1 first'-[Name] ].
prolog:error_message(console_run(Msg)) -->
    [ 'the run could not start: ~w'-[Msg] ].
prolog:error_message(mission_refused(File, Msg)) -->
    [ 'mission ~w ~w'-[File, Msg] ].

%!  mission_start(+FileOrName) is det.
%
%   mission_start/2 with no options.

mission_start(Spec) :-
    mission_start(Spec, []).

%!  mission_start(+FileOrName, +Options) is det.
%
%   Validate the mission (a file, or a name in missions/) and run it in
%   its own thread: against a fresh run from the run service at
%   $PHOENIX_CONSOLE, logging to the run folder's events.jsonl (the run
%   service writes summary.json and the figures when it ends); without
%   $PHOENIX_CONSOLE against the tactical level at $PHOENIX_TACTICAL,
%   logging to $PHOENIX_RUN_DIR/events.jsonl.  Options: tank(Tank)
%   overrides $PHOENIX_TANK and the default tank.  $PHOENIX_CONTACTS =
%   allowed: a contact is only logged (the scenario's tank.contacts), as
%   run.pl --contacts.  Raises
%   error(mission_invalid(File, Errors), _) on a bad mission (nothing
%   starts), existence_error(mission, Name) for no such mission file,
%   permission_error(start, mission, Name) while another mission runs,
%   error(mission_refused(File, Message), _) when the run service's
%   checks refuse the file before anything starts (a held pose, or the
%   planned move into it, that the scenario's hull outline cannot keep
%   the hull limit at: run/preflight.py),
%   error(console_run(Message), _) when the run service cannot start a
%   run, existence_error(environment_variable, 'PHOENIX_TACTICAL').

mission_start(Spec, Options) :-
    must_be(list, Options),
    (   mission_running(Running)
    ->  permission_error(start, mission, Running)
    ;   true
    ),
    (   option(tank(Tank), Options) -> true ; env_tank(Tank) ),
    mission_file(Spec, File),
    validate_mission(File, Tank, Mission0),
    (   getenv('PHOENIX_CONTACTS', allowed) -> Ct = allowed ; Ct = fault ),
    Mission = Mission0.put(contacts, Ct),
    % the previous mission's thread ends once its run is stopped and written
    (   catch(thread_join(phoenix_mission, _), _, true) -> true ; true ),
    start_run(Mission.name, File, Endpoint, Dir, Supervised),
    with_mutex(phoenix_console,
               ( retractall(published_state(_)),
                 retractall(published_outcome(_)),
                 retractall(stop_request),
                 retractall(current_run(_, _)),
                 assertz(current_run(Endpoint, Dir)),
                 executive_init(Mission, S0),
                 assertz(published_state(S0)),
                 assertz(published_outcome(running)) )),
    thread_create(mission_thread(Mission, Endpoint, Dir, Supervised), _,
                  [alias(phoenix_mission)]),
    print_message(informational, format("mission ~w started (run folder: ~w)",
                                        [Mission.name, Dir])).

%   start_run(+MissionName, +File, -TacticalEndpoint, -RunDir, -Supervised):
%   a fresh run from the run service, or the services already running.
%   The run service checks File as a run checks its mission before anything
%   starts (the hull outline at every held pose and along the planned move
%   into it, run/preflight.py); a refusal is error(mission_refused(File,
%   Message), _), the full messages on the console's standard error.
start_run(Name, File, Endpoint, Dir, true) :-
    run_service(Service), !,
    console_parameter(run_start_timeout_s, T),
    atom_string(Name, NameS),
    absolute_file_name(File, Abs),
    atom_string(Abs, FileS),
    catch(setup_call_cleanup(
              bridge_open(Service, C, [timeout(T), retries(0)]),
              bridge_request(C, _{type: console_run_start, mission: NameS, file: FileS}, Reply),
              bridge_close(C)),
          error(E, _),
          start_refused(E, File)),
    (   Reply.type == console_run
    ->  atom_string(Endpoint, Reply.tactical),
        atom_string(Dir, Reply.run_dir)
    ;   throw(error(console_run(Reply.reason), _))
    ).
start_run(_, _, Endpoint, Dir, false) :-
    endpoint(Endpoint),
    run_dir(Dir).

%   start_refused(+Error, +File): the run service refused File (an error
%   reply on field `file`: mission_refused/2), or could not start the run.
start_refused(bridge_refused(Reason, file), File) :- !,
    (   once(sub_string(Reason, B, _, _, "refused before"))
    ->  sub_string(Reason, B, _, 0, Why)
    ;   Why = Reason
    ),
    throw(error(mission_refused(File, Why), _)).
start_refused(E, _) :-
    error_text(error(E, _), Msg),
    throw(error(console_run(Msg), _)).

run_service(Ep) :-
    getenv('PHOENIX_CONSOLE', Ep), Ep \== ''.

mission_running(Name) :-
    published_outcome(running),
    published_state(S),
    Name = S.mission.name.

mission_thread(Mission, Endpoint, Dir, Supervised) :-
    catch(run_mission(Mission, Endpoint, Dir,
                      [observer(publish), stop_requested(stop_request)],
                      Outcome0),
          E,
          ( error_text(E, Msg), Outcome0 = failure(Msg) )),
    (   Outcome0 = transport_error(Msg1) -> Outcome = failure(Msg1) ; Outcome = Outcome0 ),
    with_mutex(phoenix_console,
               ( retractall(published_outcome(_)),
                 assertz(published_outcome(Outcome)) )),
    format(user_error, "~nmission ~w ended: ~q~n", [Mission.name, Outcome]),
    (   Supervised == true
    ->  end_run(Outcome, Dir)
    ;   true
    ).

%   end_run(+Outcome, +Dir): the run service stops the run and writes its
%   summary.json and figures.
end_run(Outcome, Dir) :-
    run_service(Service),
    console_parameter(run_end_timeout_s, T),
    (   Outcome = failure(Cause0) -> O = "failure", format(string(Cause), "~w", [Cause0])
    ;   O = "success", Cause = ""
    ),
    (   string_length(Cause, L), L > 200 -> sub_string(Cause, 0, 200, _, Cause1) ; Cause1 = Cause ),
    catch(setup_call_cleanup(
              bridge_open(Service, C, [timeout(T), retries(0)]),
              bridge_request(C, _{type: console_run_end, outcome: O, cause: Cause1}, Reply),
              bridge_close(C)),
          E, ( error_text(E, M), Reply = _{type: error, reason: M} )),
    (   Reply.type == ok
    ->  format(user_error, "run folder ~w: summary.json and figures written~n", [Dir])
    ;   format(user_error, "run folder ~w: the run could not be closed: ~w~n", [Dir, Reply.reason])
    ).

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
%   depth in SI units); fails, saying so in a warning, when there was
%   none yet.

last_fix(Fix) :-
    state(S),
    (   S.last_fix \== none
    ->  Fix = S.last_fix
    ;   print_message(warning, format("last_fix: no fix yet (phase ~w)", [S.phase])),
        fail
    ).

%!  sigma(-Sigma:dict) is semidet.
%
%   Sigma = sigma{x: Sx, y: Sy, psi: Spsi}: the eq 27 values (m, m, rad)
%   at the last fix of the current pose or station phase; fails, saying
%   why in a warning, when there is none (no fix yet in this phase, or
%   not a pose phase).

sigma(Sigma) :-
    state(S),
    (   S.sigma \== none
    ->  Sigma = S.sigma
    ;   S.last_fix == none
    ->  print_message(warning, format("sigma: no fix yet (phase ~w)", [S.phase])),
        fail
    ;   print_message(warning, format("sigma: no fix in this pose phase yet, or not a pose phase (phase ~w)",
                                      [S.phase])),
        fail
    ).

state(S) :-
    (   published_state(S0) -> S = S0 ; existence_error(mission, started) ).

%!  current_run(-TacticalEndpoint, -RunDir) is semidet.
%
%   The tactical endpoint and the run folder of the last mission started.

%!  vehicle_state(-State:dict) is det.
%
%   Ask the tactical level for the latest vehicle state (a `state_query`
%   message, answered with a `state` dict: t, action, sonar_mode, X_hat,
%   Y_hat, psi, r, depth, X_v, Y_v, last_fix_t, fixes, fault).  Each
%   calling thread uses its own socket, opened on first use.  Raises the
%   bridge's errors (bridge_timeout/2) when the tactical level does not
%   answer.

vehicle_state(State) :-
    (   run_service(_)
    ->  (   published_outcome(running), current_run(Ep, _)
        ->  true
        ;   existence_error(mission_run, vehicle_state)
        )
    ;   endpoint(Ep)
    ),
    client(Ep, C),
    bridge_request(C, _{type: state_query}, State).

%   client(+Endpoint, -Client): this thread's socket to Endpoint (the
%   socket to an earlier run's tactical level is closed).
client(Ep, C) :-
    (   console_client(Ep, C0)
    ->  C = C0
    ;   forall(retract(console_client(_, Old)), catch(bridge_close(Old), _, true)),
        console_parameter(query_timeout_s, T),
        bridge_open(Ep, C, [timeout(T), retries(1)]),
        assertz(console_client(Ep, C))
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
