/*  End-to-end tests of the strategic driver (strategic/driver.pl) and the
    command-line entry (strategic/run.pl) against a scripted fake tactical
    peer (strategic/testing/fake_tactical.py, pyzmq ROUTER) that checks
    every directive against bridge/schema.json and records it.
*/
:- module(test_strategic_driver, []).
:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(process)).
:- use_module(library(readutil)).
:- use_module(library(filesex)).
:- use_module(library(http/json)).
:- use_module('../../strategic/mission').
:- use_module('../../strategic/driver').

:- use_module(bridge_test_support, [repo_root/1]).
:- use_module(strategic_test_support).

records(Rec, Ds) :-
    read_file_to_string(Rec, Text, []),
    split_string(Text, "\n", "", Lines0),
    exclude(==(""), Lines0, Lines),
    maplist([L, D]>>atom_json_dict(L, D, [value_string_as(atom)]), Lines, Ds).

jsonl(File, Ds) :- records(File, Ds).

action_of(D, A) :- get_dict(action, D, A).

fix(T, X, Y, _{kind: fix, t: T, 'X_v': X, 'Y_v': Y}).

station_events([ _{kind: heartbeat, t: 0.0}, _{kind: started, t: 0.1},
                 _{kind: depth_reached, t: 10.0}, _{kind: target_found, t: 20.0},
                 F1, _{kind: timer, t: 150.0}, _{kind: surfaced, t: 170.0},
                 _{kind: ended, t: 170.1} ]) :-
    fix(30.0, 2.10, -2.10, F1).

:- begin_tests(strategic_driver).

test(station_keep_end_to_end) :-
    % approach reached by the fix at 30 (sigma 0.03, 0.03, 0); station
    % 120 s ends at 150; finish surfaces; the end directive gets `ended`
    mission_file(station_keep, F), validate_mission(F, M),
    station_events(Evs),
    tmp_file(run, Dir),
    with_fake_tactical(Evs, Ep, Rec,
              ( run_mission(M, Ep, Dir, [timeout(5)], Outcome),
                records(Rec, Ds) )),
    assertion(Outcome == success),
    maplist(action_of, Ds, As),
    assertion(As == [idle, idle, dive, sweep, hold, hold, surface, end]),
    nth1(5, Ds, Hold),
    assertion(Hold.'X_com' =:= 2.13), assertion(Hold.'Y_com' =:= -2.13),
    assertion(Hold.depth_com =:= 0.4),
    assertion(Hold.phase == approach),
    directory_file_path(Dir, 'events.jsonl', Log),
    jsonl(Log, Ls),
    findall(P-O, ( member(L, Ls), L.event == phase_exit, P = L.phase, O = L.outcome ), Exits),
    assertion(Exits == [dive-reached, search-target_found, approach-reached,
                        station-reached, finish-reached]),
    last(Ls, End),
    assertion(End.event == mission_end), assertion(End.outcome == success),
    delete_directory_and_contents(Dir).

test(transport_error_when_tactical_stops_answering) :-
    % the script ends after `started`: the next directive gets no reply
    mission_file(station_keep, F), validate_mission(F, M),
    tmp_file(run, Dir),
    with_fake_tactical([_{kind: started, t: 0.0}], Ep, _,
              run_mission(M, Ep, Dir, [timeout(0.3)], Outcome)),
    assertion(Outcome = transport_error(_)),
    directory_file_path(Dir, 'events.jsonl', Log),
    jsonl(Log, Ls),
    reverse(Ls, [End, Fault|_]),
    assertion(Fault.event == fault), assertion(Fault.phase == dive),
    assertion(End.event == mission_end), assertion(End.outcome == failure),
    delete_directory_and_contents(Dir).

test(stop_request_aborts) :-
    % a stop requested from the start: the dive phase ends with abort,
    % routed to nothing -> failure safe state (surface, safe, end)
    mission_file(station_keep, F), validate_mission(F, M),
    tmp_file(run, Dir),
    Evs = [ _{kind: started, t: 0.0}, _{kind: heartbeat, t: 0.5},
            _{kind: surfaced, t: 3.0}, _{kind: timer, t: 4.0},
            _{kind: ended, t: 4.1} ],
    with_fake_tactical(Evs, Ep, Rec,
              ( run_mission(M, Ep, Dir, [timeout(5), stop_requested(true)], Outcome),
                records(Rec, Ds) )),
    assertion(Outcome == failure("dive:abort (not routed)")),
    maplist(action_of, Ds, As),
    assertion(As == [idle, surface, idle, safe, end]),
    delete_directory_and_contents(Dir).

test(run_script_exit_codes) :-
    repo_root(Root),
    directory_file_path(Root, 'strategic/run.pl', Run),
    directory_file_path(Root, 'tests/prolog/bad_missions/depth.pl', Bad),
    run_script([Run, '--mission', Bad, '--validate-only'], C1, Err1),
    assertion(C1 == 2),
    assertion(sub_string(Err1, _, _, _, "depth.pl:3: dive depth")),
    assertion(sub_string(Err1, _, _, _, "depth.pl:4: dive depth")),
    run_script([Run, '--mission', five_pose, '--validate-only'], C2, _),
    assertion(C2 == 0),
    run_script([Run, '--mission', five_pose, '--tank', '-3,x,1,2,0.5'], C3, Err3),
    assertion(C3 == 2),
    assertion(sub_string(Err3, _, _, _, "--tank")),
    % the tank from the command line: a 2 m tank refuses five_pose
    run_script([Run, '--mission', five_pose, '--tank', '-1,1,-1,1,0.5', '--validate-only'], C4, Err4),
    assertion(C4 == 2),
    assertion(sub_string(Err4, _, _, _, "outside the tank")).

test(run_script_mission_success) :-
    repo_root(Root),
    directory_file_path(Root, 'strategic/run.pl', Run),
    station_events(Evs),
    tmp_file(run, Dir),
    with_fake_tactical(Evs, Ep, _,
              run_script([Run, '--mission', station_keep, '--tactical', Ep,
                          '--run-dir', Dir], Code, _)),
    assertion(Code == 0),
    delete_directory_and_contents(Dir).

:- end_tests(strategic_driver).

run_script(Args, Code, Err) :-
    setup_call_cleanup(
        process_create(path(swipl), Args,
                       [stdout(null), stderr(pipe(E)), process(PID)]),
        ( read_string(E, _, Err), process_wait(PID, exit(Code)) ),
        close(E)).
