/*  Tests of the console (strategic/console.pl): a mission in its own
    thread against the scripted fake tactical peer, queried from the
    calling thread.
*/
:- module(test_strategic_console, []).
:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(process)).
:- use_module(library(readutil)).
:- use_module(library(filesex)).
:- use_module(library(http/json)).
:- use_module('../../strategic/console').
:- use_module(bridge_test_support, [repo_root/1]).
:- use_module(strategic_test_support).

%   with_console_peer(+Events, :Goal): Goal with the console pointed (by
%   its environment variables) at a fake tactical peer playing Events and
%   at a run folder of its own, removed afterwards.
with_console_peer(Events, Goal) :-
    tmp_file(run, Dir),
    setup_call_cleanup(
        true,
        with_fake_tactical(Events, Ep, _,
                           ( setenv('PHOENIX_TACTICAL', Ep),
                             setenv('PHOENIX_RUN_DIR', Dir),
                             call(Goal) )),
        catch(delete_directory_and_contents(Dir), _, true)).

:- begin_tests(strategic_console).

test(mission_in_thread_then_queries) :-
    Evs = [ _{kind: started, t: 0.1}, _{kind: depth_reached, t: 10.0},
            _{kind: target_found, t: 20.0},
            _{kind: fix, t: 30.0, 'X_v': 2.10, 'Y_v': -2.10},
            _{kind: timer, t: 150.0}, _{kind: surfaced, t: 170.0},
            _{kind: ended, t: 170.1} ],
    with_console_peer(Evs,
        ( mission_start(station_keep),
          mission_wait(O),
          current_phase(P),
          last_fix(F),
          vehicle_state(V) )),
    assertion(O == success),
    assertion(P == success),
    assertion(F.'X_v' =:= 2.10),
    assertion(V.type == state),
    assertion(V.fixes == 3).

test(mission_stop_aborts) :-
    % simulated time stands still at 0.5 s, so no deadline can fire: the
    % only way out before the scripted `ended` is the stop request
    findall(_{kind: heartbeat, t: 0.5}, between(1, 1000, _), Hbs),
    append([[_{kind: started, t: 0.5}], Hbs, [_{kind: ended, t: 0.6}]], Evs),
    with_console_peer(Evs,
        ( mission_start(station_keep),
          mission_stop,
          mission_wait(O) )),
    assertion(O = failure(_)),
    O = failure(Cause),
    assertion(sub_string(Cause, _, _, _, "abort")).

test(bad_mission_does_not_start,
     [throws(error(mission_invalid(_, _), _))]) :-
    repo_root(Root),
    directory_file_path(Root, 'tests/prolog/bad_missions/cycle.pl', F),
    setenv('PHOENIX_TACTICAL', 'tcp://127.0.0.1:1'),
    mission_start(F).

:- end_tests(strategic_console).
