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
:- use_module(library(http/json)).
:- use_module(mission).
:- use_module(paths).
:- use_module(executive, [executive_parameter/2]).

:- initialization(main, main).

% The driver (and with it the ZeroMQ foreign library) is loaded only when
% a mission is run, so that --validate-only and --paths need no sockets.
:- dynamic run_dir/1.
:- prolog_load_context(directory, D), retractall(run_dir(_)), asserta(run_dir(D)).

%!  main is det.
%
%   Entry point: parse the command line (current_prolog_flag(argv)),
%   validate, then --validate-only, --paths or run the mission; halts with
%   the exit code documented at the top of this file.

main :-
    current_prolog_flag(argv, Argv),
    catch(parse_args(Argv, Opts), error(usage(Msg), _),
          ( usage(Usage),
            format(user_error, "run.pl: ~s~n~s~n", [Msg, Usage]),
            halt(2) )),
    run(Opts).

usage("usage: swipl strategic/run.pl --mission FILE [--tactical ENDPOINT --run-dir DIR] [--tank Xmin,Xmax,Ymin,Ymax,SonarX[,CylinderR]] [--contacts fault|allowed] [--validate-only [--info]] [--paths]").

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
    run_dir(Here),
    directory_file_path(Here, driver, DriverFile),
    use_module(DriverFile),
    (   memberchk(contacts(Ct), Opts) -> true ; Ct = fault ),
    Mission1 = Mission.put(contacts, Ct),
    driver:run_mission(Mission1, Endpoint, Dir, [], Outcome),
    report(Outcome, Code),
    halt(Code).

%   print_info(+Mission): the JSON line of --info
print_info(Mission) :-
    executive_parameter(safe_dwell_s, Dw),
    Safe is Mission.surface_time_limit + Dw,
    (   Mission.budget == none -> B = null ; B = Mission.budget ),
    atom_string(Mission.name, Name),
    json_write_dict(user_output, _{name: Name, budget: B, safe_time_s: Safe}, [width(0)]),
    nl.

report(success, 0) :-
    format("mission success~n").
report(failure(Cause), 1) :-
    format("mission failure: ~s~n", [Cause]).
report(transport_error(Msg), 3) :-
    format(user_error, "transport error: ~s~n", [Msg]).

%   parse_args(+Argv, -Options); throws error(usage(Message), _)
parse_args(Argv, Opts) :-
    parse(Argv, Opts0),
    (   memberchk(mission(_), Opts0)
    ->  Opts = Opts0
    ;   usage_error("--mission FILE is required", [])
    ).

parse([], []).
parse(['--mission', F|T], [mission(F)|Os]) :- !, parse(T, Os).
parse(['--tactical', E|T], [tactical(E)|Os]) :- !, parse(T, Os).
parse(['--run-dir', D|T], [run_dir(D)|Os]) :- !, parse(T, Os).
parse(['--tank', S|T], [tank(Tank)|Os]) :- !, parse_tank(S, Tank), parse(T, Os).
parse(['--validate-only'|T], [validate_only|Os]) :- !, parse(T, Os).
parse(['--info'|T], [info|Os]) :- !, parse(T, Os).
parse(['--contacts', C|T], [contacts(A)|Os]) :- !,
    (   memberchk(C, [fault, allowed]) -> A = C
    ;   usage_error("--contacts ~w: expected fault or allowed", [C])
    ),
    parse(T, Os).
parse(['--paths'|T], [paths|Os]) :- !, parse(T, Os).
parse([A|_], _) :-
    (   memberchk(A, ['--mission', '--tactical', '--run-dir', '--tank', '--contacts'])
    ->  usage_error("~w needs a value", [A])
    ;   usage_error("unknown argument ~w", [A])
    ).

parse_tank(S, tank(X0, X1, Y0, Y1, Sx, R)) :-
    split_string(S, ",", " ", Parts),
    (   ( length(Parts, 5) ; length(Parts, 6) ),
        maplist([P, N]>>catch(number_string(N, P), _, fail), Parts, Ns)
    ->  (   Ns = [X0, X1, Y0, Y1, Sx, R] -> true
        ;   Ns = [X0, X1, Y0, Y1, Sx], mission_parameter(cylinder_radius_m, R)
        ),
        (   X0 < X1, Y0 < Y1, Sx >= 0, R > 0
        ->  true
        ;   usage_error("--tank ~w: need Xmin < Xmax, Ymin < Ymax, SonarX >= 0, CylinderR > 0 (m)", [S])
        )
    ;   usage_error("--tank ~w: expected five or six numbers Xmin,Xmax,Ymin,Ymax,SonarX[,CylinderR] (m)", [S])
    ).

usage_error(Fmt, Args) :-
    format(string(Msg), Fmt, Args),
    throw(error(usage(Msg), _)).
