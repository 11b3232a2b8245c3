/*  Command-line driver of the strategic level.

    swipl strategic/run.pl --mission FILE --tactical ENDPOINT --run-dir DIR
                           [--tank Xmin,Xmax,Ymin,Ymax,SonarX[,CylinderR]]
                           [--contacts fault|allowed]
                           [--validate-only [--info]] [--paths]

    --contacts allowed: a contact event is logged only (the scenario's
    tank.contacts = "allowed"); fault (default): it ends the phase with
    the outcome contact, or fault when the phase does not route contact.
    --info with --validate-only: also print one JSON line with the
    mission's name, budget (s, null when none) and safe_time_s, the longest
    simulated time the failure safe state may take after the budget ends
    (surfacing limit plus the safe dwell).

    Exit codes: 0 mission success (or --validate-only / --paths done);
    1 mission failure (it ended in the safe state); 2 the mission file or
    the command line was refused (nothing was connected); 3 transport
    error (the tactical level stopped answering), logged in events.jsonl.
*/

:- module(run, [main/0]).
:- use_module(library(error)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(main), [argv_options/4]).
:- use_module(library(http/json)).
:- use_module(search_paths).
:- use_module(mission).
:- use_module(paths).
:- use_module(tank).
:- use_module(executive, [executive_parameter/2]).

:- initialization(main, main).

%!  main is det.
%
%   Entry point: parse the command line (current_prolog_flag(argv), with
%   library(main)'s argv_options/4 and the options of opt_type/3),
%   validate, then --validate-only, --paths or run the mission; halts with
%   the exit code documented at the top of this file.

main :-
    current_prolog_flag(argv, Argv),
    argv_options(Argv, Positional, Opts0, [on_error(halt(2))]),
    catch(check_args(Positional, Opts0, Opts), error(usage(Msg), _),
          ( usage(Usage),
            format(user_error, "run.pl: ~s~n~s~n", [Msg, Usage]),
            halt(2) )),
    run(Opts).

usage("usage: swipl strategic/run.pl --mission FILE [--tactical ENDPOINT --run-dir DIR] [--tank Xmin,Xmax,Ymin,Ymax,SonarX[,CylinderR]] [--contacts fault|allowed] [--validate-only [--info]] [--paths]").

% The options (argv_options/4 reads --run-dir as run_dir, and so on).
opt_type(mission,       mission,       atom).
opt_type(tactical,      tactical,      atom).
opt_type(run_dir,       run_dir,       atom).
opt_type(tank,          tank,          string).
opt_type(validate_only, validate_only, boolean).
opt_type(paths,         paths,         boolean).
opt_type(info,          info,          boolean).
opt_type(contacts,      contacts,      oneof([fault, allowed])).

opt_help(mission,       "mission file, or a name in missions/").
opt_help(tactical,      "endpoint of the tactical level").
opt_help(run_dir,       "run folder (events.jsonl)").
opt_help(tank,          "Xmin,Xmax,Ymin,Ymax,SonarX[,CylinderR] (m) of the tank poses are checked against").
opt_help(validate_only, "validate the mission and exit").
opt_help(paths,         "print the mission's outcome paths as JSON and exit").
opt_help(info,          "with --validate-only: one JSON line with the name, budget and safe-state time").
opt_help(contacts,      "fault (default): a contact ends the phase; allowed: it is only logged").

run(Opts) :-
    memberchk(mission(Spec), Opts),
    (   memberchk(tank(Tank), Opts) -> true ; default_tank(Tank) ),
    catch(mission_file(Spec, File), error(existence_error(mission, _), _),
          ( format(user_error, "~w:0: no such mission file~n", [Spec]), halt(2) )),
    mission_check(File, Tank, Mission, Errors),
    (   Errors \== []
    ->  print_mission_errors(user_error, Errors),
        halt(2)
    ;   true
    ),
    (   memberchk(validate_only, Opts)
    ->  format("~w: valid (~w)~n", [File, Mission.name]),
        (   memberchk(info, Opts) -> print_info(Mission) ; true ),
        halt(0)
    ;   memberchk(paths, Opts)
    ->  print_paths_json(user_output, Mission),
        halt(0)
    ;   true
    ),
    (   memberchk(tactical(Endpoint), Opts), memberchk(run_dir(Dir), Opts)
    ->  true
    ;   usage(U),
        format(user_error, "run.pl: --tactical and --run-dir are needed to run a mission~n~s~n", [U]),
        halt(2)
    ),
    % the driver (and with it the ZeroMQ foreign library) is loaded only
    % when a mission is run, so that --validate-only and --paths need no sockets
    use_module(phoenix(strategic/driver)),
    (   memberchk(contacts(Ct), Opts) -> true ; Ct = fault ),
    Mission1 = Mission.put(contacts, Ct),
    driver:run_mission(Mission1, Endpoint, Dir, [], Outcome),
    report(Outcome, Code),
    halt(Code).

%   print_info(+Mission): the JSON line of --info: the name, the budget
%   (s or null), the safe-state time (s) and every pose the mission holds
%   (pose and station phases, in line order: the phase, the line of its
%   clause, X and Y in m and the heading in rad), so that the run's
%   preflight can check them against what only the world knows (the hull
%   outline of the scenario: run/preflight.py), the initial phase and,
%   for every phase, the phases it may be followed by (its successors
%   that are not terminals), from which the preflight finds the moves
%   between held poses (the transits it checks)
print_info(Mission) :-
    executive_parameter(safe_dwell_s, Dw),
    Safe is Mission.surface_time_limit + Dw,
    (   Mission.budget == none -> B = null ; B = Mission.budget ),
    atom_string(Mission.name, Name),
    findall(_{phase: PN, line: L, x_m: X, y_m: Y, psi_rad: P},
            ( member(Ph, Mission.phases),
              held_pose(Ph.command, X, Y, P),
              atom_string(Ph.name, PN), L = Ph.line ),
            Poses),
    atom_string(Mission.initial, Init),
    findall(_{name: PN, next: Next},
            ( member(Ph, Mission.phases),
              atom_string(Ph.name, PN),
              findall(NS, ( member(_-N, Ph.successors), \+ terminal(N), atom_string(N, NS) ), Next0),
              sort(Next0, Next) ),
            Graph),
    json_write_dict(user_output, _{name: Name, budget: B, safe_time_s: Safe, poses: Poses,
                                   initial: Init, phases: Graph}, [width(0)]),
    nl.

held_pose(pose(X, Y, P), X, Y, P).
held_pose(station(X, Y, P, _), X, Y, P).

report(success, 0) :-
    format("mission success~n").
report(failure(Cause), 1) :-
    format("mission failure: ~s~n", [Cause]).
report(transport_error(Msg), 3) :-
    format(user_error, "transport error: ~s~n", [Msg]).

%   check_args(+Positional, +Options0, -Options): Options0 with the tank
%   text read and `true` flags as plain atoms; throws error(usage(Message), _)
check_args(Positional, Opts0, Opts) :-
    (   Positional == []
    ->  true
    ;   Positional = [A|_],
        usage_error("unknown argument ~w", [A])
    ),
    (   memberchk(mission(_), Opts0)
    ->  true
    ;   usage_error("--mission FILE is required", [])
    ),
    foldl(check_opt, Opts0, Opts1, []),
    Opts = Opts1.

check_opt(tank(S), [tank(Tank)|T], T) :- !,
    catch(tank_string(S, Tank), error(domain_error(tank_text, _), _),
          usage_error("--tank ~w: expected five or six numbers Xmin,Xmax,Ymin,Ymax,SonarX[,CylinderR] (m) with Xmin < Xmax, Ymin < Ymax, SonarX >= 0, CylinderR > 0", [S])).
check_opt(validate_only(true), [validate_only|T], T) :- !.
check_opt(paths(true), [paths|T], T) :- !.
check_opt(validate_only(false), T, T) :- !.
check_opt(paths(false), T, T) :- !.
check_opt(info(true), [info|T], T) :- !.
check_opt(info(false), T, T) :- !.
check_opt(O, [O|T], T).

usage_error(Fmt, Args) :-
    format(string(Msg), Fmt, Args),
    throw(error(usage(Msg), _)).
