/*  Tests of the outcome-path listing (strategic/paths.pl) on a small
    mission whose paths are enumerated by hand.
*/
:- module(test_strategic_paths, []).
:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(http/json)).
:- use_module('../../strategic/mission').
:- use_module('../../strategic/paths').

mission_text(Text, M) :-
    setup_call_cleanup(tmp_file_stream(text, F, S), write(S, Text), close(S)),
    call_cleanup(validate_mission(F, M), delete_file(F)).

:- begin_tests(strategic_paths).

test(small_mission_paths) :-
    % d -reached-> p -reached-> success; p -target_lost-> s -target_found-> p
    % (p already on the path: not simple, dropped); every fault -> failure
    mission_text("
mission(m, []).
initial(d).
phase(d, dive(0.4), [], [reached -> p, fault -> failure]).
phase(p, pose(1.5, 0.0, 0.0), [], [reached -> success, target_lost -> s, fault -> failure]).
phase(s, sweep, [], [target_found -> p, fault -> failure]).
", M),
    mission_paths(M, Ps),
    assertion(Ps == [ [d-reached, p-reached, success],
                      [d-reached, p-target_lost, s-fault, failure],
                      [d-reached, p-fault, failure],
                      [d-fault, failure] ]).

test(five_pose_paths_end_in_terminals) :-
    mission_file(five_pose, F),
    validate_mission(F, M),
    mission_paths(M, Ps),
    % exactly one all-nominal success path
    include([P]>>last(P, success), Ps, Ok),
    assertion(Ok == [[dive-reached, search-target_found, pose1-reached, pose2-reached,
                      pose3-reached, pose4-reached, pose5-reached, finish-reached, success]]),
    forall(member(P, Ps), ( last(P, T), memberchk(T, [success, failure]) )).

test(paths_as_json) :-
    mission_text("
mission(w, []).
initial(a).
phase(a, wait(1), [], [reached -> success, fault -> failure]).
", M),
    with_output_to(string(S), print_paths_json(current_output, M)),
    atom_json_dict(S, J, []),
    assertion(J.mission == "w"),
    assertion(J.count == 2),
    J.paths = [P1, P2],
    assertion(P1.terminal == "success"),
    assertion(P1.steps = [_{phase: "a", outcome: "reached"}]),
    assertion(P2.terminal == "failure").

:- end_tests(strategic_paths).
