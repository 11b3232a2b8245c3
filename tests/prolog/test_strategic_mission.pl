/*  Tests of the mission validator (strategic/mission.pl): every class of
    error on a bad mission file under tests/prolog/bad_missions/, with its
    line and message; the shipped missions are valid.
*/
:- module(test_strategic_mission, []).
:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(readutil)).
:- use_module('../../strategic/mission').

:- prolog_load_context(directory, D), asserta(here(D)).

bad(Name, File) :-
    here(D), format(atom(File), '~w/bad_missions/~w.pl', [D, Name]).

shipped(Name, File) :-
    here(D), format(atom(File), '~w/../../missions/~w.pl', [D, Name]).

%   errors(+BadName, -LineMessages): the errors as Line-Message, sorted
errors(Name, LMs) :-
    bad(Name, File),
    default_tank(Tank),
    mission_check(File, Tank, M, Errs),
    assertion(var(M)),
    assertion(forall(member(mission_error(F, _, _), Errs), F == File)),
    findall(L-Msg, member(mission_error(_, L, Msg), Errs), LMs).

%   has(+LineMessages, +Line, +Substring)
has(LMs, Line, Sub) :-
    member(Line-Msg, LMs),
    sub_string(Msg, _, _, _, Sub), !.

:- begin_tests(strategic_mission).

test(shipped_missions_valid, [forall(member(N, [five_pose, station_keep, lost_target]))]) :-
    shipped(N, F),
    validate_mission(F, M),
    assertion(M.name == N).

test(five_pose_is_table_1) :-
    % the poses of Table 1 in order, psi in radians
    shipped(five_pose, F),
    validate_mission(F, M),
    findall(X/Y/P, ( member(Ph, M.phases), Ph.command = pose(X, Y, P) ), Poses),
    assertion(Poses == [2.13/ -2.13/0.0, 2.13/0.0/0.0, 2.13/2.13/0.0,
                        2.13/0.0/0.5236, -2.74/ -2.13/0.0]),
    assertion(M.completion.sigma_x == 0.08),
    assertion(M.completion.sigma_psi == 0.1),
    mission_phase(M, dive, Dive),
    assertion(Dive.command == dive(0.4)).

test(per_phase_completion_override) :-
    % station_keep's station phase: sigma_psi(deg(5)) = 0.0872664.. rad
    shipped(station_keep, F),
    validate_mission(F, M),
    mission_phase(M, station, S),
    assertion(abs(S.completion.sigma_psi - 5*pi/180) < 1e-12),
    assertion(S.completion.sigma_x == 0.08).

test(directives_refused_not_run) :-
    errors(directives, E),
    assertion(has(E, 2, "directive refused")),
    assertion(has(E, 3, "directive refused: :-shell(")),
    assertion(has(E, 4, "use_foreign_library")),
    assertion(length(E, 3)),
    % nothing was executed
    assertion(\+ catch(user:strategic_test_pwned, _, fail)),
    assertion(\+ exists_file(strategic_test_pwned)).

test(syntax_errors_each_line) :-
    errors(syntax, E),
    assertion(has(E, 3, "syntax error")),
    assertion(has(E, 4, "syntax error")),
    assertion(length(E, 2)).

test(unknown_command) :-
    errors(unknown_command, E),
    assertion(has(E, 3, "unknown command fly(3)")),
    assertion(length(E, 1)).

test(unknown_options) :-
    errors(unknown_option, E),
    assertion(has(E, 1, "unknown mission option speed")),
    assertion(has(E, 4, "unknown phase option colour")),       % line of the option
    assertion(has(E, 6, "unknown completion option gain")),
    assertion(length(E, 3)).

test(unknown_phase) :-
    errors(unknown_phase, E),
    assertion(has(E, 5, "leads to unknown phase nowhere")),     % line of the successor
    assertion(length(E, 1)).

test(unreachable_phase) :-
    errors(unreachable, E),
    assertion(has(E, 4, "phase island is unreachable")),
    assertion(length(E, 1)).

test(missing_and_impossible_outcomes) :-
    errors(missing_outcome, E),
    assertion(has(E, 3, "outcome target_lost has no successor")),
    assertion(has(E, 3, "outcome timeout has no successor")),
    assertion(has(E, 5, "outcome reached can never happen")),
    assertion(length(E, 3)).

test(impossible_outcomes) :-
    errors(impossible_outcome, E),
    assertion(has(E, 5, "outcome target_lost can never happen")),
    assertion(has(E, 5, "no time_limit")),
    assertion(length(E, 2)).

test(duplicate_phase) :-
    errors(duplicate, E),
    assertion(has(E, 4, "duplicate phase a (first defined at line 3)")),
    assertion(length(E, 1)).

test(cycle_with_no_exit) :-
    errors(cycle, E),
    assertion(has(E, 4, "phase b can never end the mission")),
    assertion(has(E, 5, "phase c can never end the mission")),
    assertion(length(E, 2)).

test(poses_outside_the_tank) :-
    % (2.9, 0, 0): sonar head at X = 3.4 beyond the wall X = 2.96
    % (0, 2.99, 180 deg): centre of mass 0.01 m from Y = 3
    % station (-2.5, 0, pi): sonar head at X = -3.0, 0.04 m from X = -3.04
    % (2.13, -2.13, 0) of Table 1 is inside
    errors(outside_tank, E),
    assertion(has(E, 3, "sonar head is closer than 0.05 m to the wall X = 2.96")),
    assertion(has(E, 5, "centre of mass is closer than 0.05 m to the wall Y = 3")),
    assertion(has(E, 7, "sonar head is closer than 0.05 m to the wall X = -3.04")),
    assertion(length(E, 3)).

test(keep_out_circle) :-
    % keep-out radius 0.25 + 0.25 = 0.5 m; the head is 0.5 m ahead:
    % p1 (0.05, 0, 0): CoM 0.05 m from the centre, head 0.55 m (outside)
    % p2 (-0.8, 0, 0): head at (-0.3, 0), 0.3 m from the centre
    % p3 station (1.2, 0, 180 deg): head at (0.7, 0), just outside: valid
    %    (the envelope's nearest pose, CoM 1.2 m from the centre)
    % p4 (0, 0.9, -90 deg): head at (0, 0.4)
    errors(keep_out, E),
    assertion(has(E, 5, "inside the cylinder's keep-out circle (radius 0.5 m = cylinder 0.25 m + margin 0.25 m): its centre of mass is 0.0500 m from the cylinder's centre")),
    assertion(has(E, 7, "its sonar head is 0.3000 m from the cylinder's centre")),
    assertion(has(E, 11, "its sonar head is 0.4000 m from the cylinder's centre")),
    assertion(length(E, 3)).

test(keep_out_radius_from_the_tank) :-
    % a larger cylinder (tank/6): p3's head, 0.7 m from the centre, is now inside
    bad(keep_out, F),
    mission_check(F, tank(-3.04, 2.96, -3.0, 3.0, 0.5, 0.5), _, Errs),
    findall(L, member(mission_error(_, L, _), Errs), Ls),
    assertion(Ls == [5, 7, 9, 11]).

test(keep_out_accepts_every_heading_at_1_2_m) :-
    % the envelope: a CoM 1.2 m from the cylinder's centre is accepted at any heading
    mission_parameter(keep_out_margin_m, Mg),
    default_tank(tank(_, _, _, _, S, R)),
    assertion(R + Mg < 1.2 - S),
    forall(between(0, 35, K),
           ( A is K*10*pi/180, X is 1.2*cos(A), Y is 1.2*sin(A), H is A + pi,
             format(atom(Text), "mission(m, []). initial(p). phase(p, pose(~w, ~w, ~w), [], [reached -> success, target_lost -> failure, fault -> failure]).", [X, Y, H]),
             setup_call_cleanup(tmp_file_stream(text, F, St), write(St, Text), close(St)),
             call_cleanup(mission_check(F, tank(-3.04, 2.96, -3.0, 3.0, 0.5), _, Errs), delete_file(F)),
             assertion(Errs == []) )).

test(tank_given_by_caller) :-
    % in a bigger tank the same file is valid
    bad(outside_tank, F),
    mission_check(F, tank(-10, 10, -10, 10, 0.5), M, Errs),
    assertion(Errs == []),
    assertion(M.name == outside_tank).

test(non_positive_numbers) :-
    errors(nonpositive, E),
    assertion(has(E, 1, "budget (s) must be a positive number, found abc")),
    assertion(has(E, 2, "sigma_x (m) must be a positive number, found -1")),
    assertion(has(E, 2, "dwell (consecutive fixes) must be a positive integer, found 0")),
    assertion(has(E, 4, "time_limit (s) must be a positive number, found 0")),
    assertion(has(E, 4, "wait duration (s) must be a positive number, found 0")),
    assertion(has(E, 6, "no_progress (s) must be a positive number, found -5")),
    assertion(has(E, 6, "w_edot (dimensionless) must be a positive number, found 0")),
    assertion(length(E, 7)).

test(depth_range) :-
    errors(depth, E),
    assertion(has(E, 3, "dive depth must be a number in 0..1.8 m, found 2.5")),
    assertion(has(E, 4, "found -0.1")),
    assertion(length(E, 2)).

test(unknown_clauses_rules_variables) :-
    errors(unknown_clause, E),
    assertion(has(E, 3, "unknown clause helper/1")),
    assertion(has(E, 4, "rule refused")),
    assertion(has(E, 5, "variables are not allowed in a mission file (Next)")),
    assertion(length(E, 3)).

test(missing_facts) :-
    errors(missing_facts, E),
    assertion(has(E, 1, "missing mission/2 fact")),
    assertion(has(E, 1, "missing initial/1 fact")),
    assertion(length(E, 2)).

test(validate_throws_with_all_errors,
     [throws(error(mission_invalid(_, [_, _]), _))]) :-
    bad(depth, F),
    validate_mission(F, _).

test(error_text_is_file_line_message) :-
    mission_error_text(mission_error('m.pl', 7, "bad thing"), T),
    assertion(T == "m.pl:7: bad thing").

test(missing_file, [throws(error(existence_error(file, _), _))]) :-
    mission_check('/nonexistent/mission.pl', tank(-3, 3, -3, 3, 0.5), _, _).

test(bad_tank, [throws(error(domain_error(_, _), _))]) :-
    shipped(five_pose, F),
    mission_check(F, tank(3, -3, -3, 3, 0.5), _, _).

test(required_outcomes_table) :-
    command_outcomes(pose(0.0, 0.0, 0.0), [time_limit(1.0)], R, P),
    assertion(R == [reached, target_lost, fault, timeout]),
    assertion(P == [reached, target_lost, fault, timeout, contact, abort]),
    command_outcomes(sweep, [], R2, _),
    assertion(R2 == [target_found, fault]).

test(readme_example_is_valid) :-
    % the full example of strategic/README.md (the prolog block that
    % starts with mission(five_pose, ...)) validates
    here(D), format(atom(R), '~w/../../strategic/README.md', [D]),
    read_file_to_string(R, Text, []),
    sub_string(Text, B, _, _, "```prolog\nmission(five_pose"), !,
    B1 is B + 10,
    sub_string(Text, B1, _, 0, Rest),
    sub_string(Rest, E, _, _, "```"), !,
    sub_string(Rest, 0, E, _, Example),
    setup_call_cleanup(tmp_file_stream(text, F, S), write(S, Example), close(S)),
    call_cleanup(mission_check(F, tank(-3.04, 2.96, -3.0, 3.0, 0.5), M, Errs),
                 delete_file(F)),
    assertion(Errs == []),
    assertion(M.name == five_pose).

test(mission_by_name) :-
    mission_file(five_pose, F),
    assertion(sub_atom(F, _, _, 0, 'missions/five_pose.pl')).

:- end_tests(strategic_mission).
