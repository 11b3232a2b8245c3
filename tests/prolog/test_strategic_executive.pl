/*  Tests of the pure executive (strategic/executive.pl) over synthetic
    event sequences: no sockets.  Expected directives and outcomes follow
    from the mission text and the rules of strategic/README.md.
*/
:- module(test_strategic_executive, []).
:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module('../../strategic/mission').
:- use_module('../../strategic/executive').

:- prolog_load_context(directory, D), asserta(here(D)).

%   mission_text(+Text, -Mission): validate a mission given as text
mission_text(Text, M) :-
    setup_call_cleanup(tmp_file_stream(text, F, S),
                       write(S, Text),
                       close(S)),
    call_cleanup(validate_mission(F, M), delete_file(F)).

%   run(+Mission, +Events, -State, -Directives, -Logs): step through Events
run(M, Evs, S, Ds, Logs) :-
    executive_init(M, S0),
    run_(Evs, S0, S, Ds, Logs0),
    append(Logs0, Logs).

run_([], S, S, [], []).
run_([E|Es], S0, S, [D|Ds], [L|Ls]) :-
    executive_step(S0, E, S1, D, L),
    run_(Es, S1, S, Ds, Ls).

ev(K, T, _{kind: K, t: T}).
fix(T, X, Y, Xd, Yd, Psi, R,
    _{kind: fix, t: T, 'X_v': X, 'Y_v': Y, 'Xdot': Xd, 'Ydot': Yd, psi: Psi, r: R}).

actions(Ds, As) :-
    include(is_dict, Ds, Ds1),
    maplist([D, A]>>get_dict(action, D, A), Ds1, As).

exits(Logs, Es) :-
    findall(P-O, ( member(L, Logs), L.event == phase_exit,
                   P = L.phase, O = L.outcome ), Es).

small_text("
mission(small, []).
initial(p).
phase(p, pose(1.0, 0.0, 0.0), [time_limit(10), no_progress(4)],
      [reached -> w, target_lost -> s, timeout -> abort, no_progress -> abort,
       fault -> failure, abort -> abort]).
phase(s, sweep, [time_limit(5)], [target_found -> p, timeout -> abort, fault -> abort]).
phase(w, wait(3), [], [reached -> st, fault -> failure]).
phase(st, station(1.0, 0.0, 0.0, 6), [], [reached -> success, target_lost -> failure, fault -> failure]).
phase(abort, surface, [time_limit(20)], [reached -> failure, timeout -> failure, fault -> failure]).
").

small(M) :- small_text(T), mission_text(T, M).

:- begin_tests(strategic_executive).

test(five_pose_whole_run_success) :-
    here(D), atom_concat(D, '/../../missions/five_pose.pl', F),
    validate_mission(F, M),
    ev(heartbeat, 0.0, H0), ev(started, 0.1, St), ev(depth_reached, 12.0, Dr),
    ev(target_found, 30.0, Tf),
    % pose 1: first fix on the set-point but moving too fast (sigma_x 0.15)
    fix(40.0, 2.13, -2.13, 0.15, 0.0, 0.0, 0.0, F1a),
    fix(45.0, 2.10, -2.15, 0.01, -0.02, 0.05, 0.01, F1b),   % sigma (0.04,0.04,0.06)
    fix(60.0, 2.12, 0.01, 0.0, 0.0, 0.0, 0.0, F2),
    ev(heartbeat, 61.0, H1),
    fix(80.0, 2.14, 2.12, 0.0, 0.0, 0.01, 0.0, F3),
    % pose 4: heading 0.5236; first fix heading 0.3 -> sigma_psi 0.22
    fix(90.0, 2.13, 0.0, 0.0, 0.0, 0.3, 0.0, F4a),
    fix(95.0, 2.13, 0.0, 0.0, 0.0, 0.52, 0.0, F4b),
    fix(130.0, -2.70, -2.13, 0.0, 0.0, 0.0, 0.0, F5),
    ev(surfaced, 150.0, Sf), ev(ended, 150.1, En),
    run(M, [H0, St, Dr, Tf, F1a, F1b, F2, H1, F3, F4a, F4b, F5, Sf, En], S, Ds, Logs),
    actions(Ds, As),
    % F1a too fast and F4a heading off: idle (carry on); others reach
    assertion(As == [idle, dive, sweep, hold, idle, hold, hold, idle, hold,
                     idle, hold, surface, end]),
    assertion(last(Ds, none)),
    findall(X/Y/P/Dp, ( member(Dd, Ds), is_dict(Dd), Dd.action == hold,
                        X = Dd.'X_com', Y = Dd.'Y_com', P = Dd.psi_com, Dp = Dd.depth_com ),
            Holds0),
    list_to_set(Holds0, Holds),
    assertion(Holds == [2.13/ -2.13/0.0/0.4, 2.13/0.0/0.0/0.4, 2.13/2.13/0.0/0.4,
                        2.13/0.0/0.5236/0.4, -2.74/ -2.13/0.0/0.4]),
    exits(Logs, Es),
    assertion(Es == [dive-reached, search-target_found, pose1-reached, pose2-reached,
                     pose3-reached, pose4-reached, pose5-reached, finish-reached]),
    executive_outcome(S, O),
    assertion(O == success),
    assertion(executive_finished(S)),
    last(Logs, End),
    assertion(End.event == mission_end),
    assertion(End.outcome == success),
    % pose 1 exit logged with the sigma and sonar position of its last fix
    member(L1, Logs), L1.event == phase_exit, L1.phase == pose1, !,
    assertion(L1.'X_v' == 2.10),
    assertion(abs(L1.sigma.psi - 0.06) < 1e-9).

test(directive_has_every_field_as_float) :-
    small(M),
    executive_init(M, S0),
    ev(started, 1, E),                      % integer time accepted
    executive_step(S0, E, _, D, _),
    assertion(D.action == hold),
    forall(member(K, ['X_com', 'Y_com', psi_com, depth_com, wake_at]),
           ( get_dict(K, D, V), assertion(float(V)) )),
    assertion(D.phase == "p"),
    assertion(D.type == directive).

%   the mission's own eq 27 completion travels with each directive (for the
%   operator's view) and is logged at phase_enter: the phase's where it has
%   one, the mission's elsewhere and outside a phase
test(directive_and_phase_enter_carry_the_phases_completion) :-
    mission_text("
mission(own, []).
completion([sigma_x(0.09), w_edot(1.5)]).
initial(p).
phase(p, pose(1.0, 0.0, 0.0), [time_limit(10), completion([sigma_psi(deg(5))])],
      [reached -> q, target_lost -> failure, timeout -> failure, fault -> failure]).
phase(q, pose(2.0, 0.0, 0.0), [time_limit(10)],
      [reached -> success, target_lost -> failure, timeout -> failure, fault -> failure]).
", M),
    executive_init(M, S0),
    executive_initial_directive(S0, D0),
    assertion(D0.sigma_o_x =:= 0.09), assertion(D0.sigma_o_psi =:= 0.1),
    ev(started, 1, E),
    executive_step(S0, E, _, D1, Logs),
    assertion(D1.phase == "p"),
    assertion(D1.sigma_o_x =:= 0.09), assertion(D1.sigma_o_y =:= 0.08),
    assertion(abs(D1.sigma_o_psi - 5*pi/180) < 1e-12),
    assertion(D1.w_e =:= 1.0), assertion(D1.w_edot =:= 1.5),
    forall(member(K, [sigma_o_x, sigma_o_y, sigma_o_psi, w_e, w_edot]),
           ( get_dict(K, D1, V), assertion(float(V)) )),
    member(L, Logs), L.event == phase_enter, !,
    assertion(L.phase == p),
    assertion(abs(L.sigma_o.psi - 5*pi/180) < 1e-12),
    assertion(L.sigma_o.x =:= 0.09), assertion(L.w_edot =:= 1.5), assertion(L.dwell_required =:= 1).

test(wake_at_earliest_deadline) :-
    % entered p at 5: timeout at 15, no_progress at 9 -> wake 9.0;
    % an improving fix at 7 moves no_progress to 11 -> wake 11.0
    small(M),
    ev(started, 5.0, St),
    fix(7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, Fx),
    ev(heartbeat, 7.5, Hb),
    run(M, [St, Fx, Hb], _, [D1, D2, D3], _),
    assertion(D1.wake_at == 9.0),
    assertion(D2.wake_at == 11.0),
    assertion(D3.action == idle),
    assertion(D3.wake_at == 11.0).

test(timeout_is_recorded_as_timeout) :-
    % improving fixes keep no_progress away; the time limit fires at 10
    small(M),
    ev(started, 0.0, St),
    fix(3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, F1),
    fix(6.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, F2),
    fix(9.0, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0, F3),
    ev(timer, 10.0, Tm),
    run(M, [St, F1, F2, F3, Tm], S, Ds, Logs),
    exits(Logs, Es),
    assertion(Es == [p-timeout]),
    assertion(S.phase == abort),
    last(Ds, D), assertion(D.action == surface),
    assertion(D.depth_com == 0.0).

test(no_progress_fires) :-
    % one fix at 1, nothing better for 4 s -> no_progress at 5
    small(M),
    ev(started, 0.0, St),
    fix(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, F1),
    fix(3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, F2),     % same sigma: no improvement
    ev(timer, 5.0, Tm),
    run(M, [St, F1, F2, Tm], _, _, Logs),
    exits(Logs, Es),
    assertion(Es == [p-no_progress]).

test(target_lost_routes_to_research_and_back) :-
    small(M),
    ev(started, 0.0, St), ev(target_lost, 2.0, Tl), ev(target_found, 3.0, Tf),
    run(M, [St, Tl, Tf], S, Ds, Logs),
    exits(Logs, Es),
    assertion(Es == [p-target_lost, s-target_found]),
    actions(Ds, As), assertion(As == [hold, sweep, hold]),
    assertion(S.phase == p),
    assertion(S.entered == 3.0).

test(wait_and_station_end_after_their_duration) :-
    % p reached at 2; wait(3) -> 5; station 6 s -> 11 (fixes do not end it)
    small(M),
    ev(started, 0.0, St),
    fix(2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, F1),
    ev(heartbeat, 4.0, H1), ev(timer, 5.0, T1),
    fix(6.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, F2),
    ev(timer, 11.0, T2), ev(ended, 11.1, En),
    run(M, [St, F1, H1, T1, F2, T2, En], S, Ds, Logs),
    exits(Logs, Es),
    assertion(Es == [p-reached, w-reached, st-reached]),
    actions(Ds, As), assertion(As == [hold, idle, idle, hold, idle, end]),
    nth1(3, Ds, DW), assertion(DW.wake_at == 5.0),
    nth1(4, Ds, DS), assertion(DS.wake_at == 11.0),
    executive_outcome(S, O), assertion(O == success).

test(fault_routed) :-
    small(M),
    ev(started, 0.0, St),
    E = _{kind: fault, t: 1.0, detail: "thruster"},
    run(M, [St, E], S, _, Logs),
    exits(Logs, Es),
    assertion(Es == [p-fault]),
    member(F, Logs), F.event == fault, !,
    assertion(F.detail == "thruster"),
    assertion(S.phase == failure).

contact_ev(T, Body, Obstacle,
           _{kind: contact, t: T, detail: D}) :-
    format(string(D), "body=~w obstacle=~w speed_m_s=0.0400 impulse_N_s=1.5000", [Body, Obstacle]).

test(contact_unrouted_takes_the_fault_path) :-
    % phase p routes fault -> failure but not contact: the fault path, cause names the contact
    small(M),
    ev(started, 0.0, St), contact_ev(3.06, head, east_wall, C),
    run(M, [St, C], S, Ds, Logs),
    exits(Logs, Es),
    assertion(Es == [p-fault]),
    member(L, Logs), L.event == contact, !,
    assertion(L.body == "head"), assertion(L.obstacle == "east_wall"),
    assertion(L.speed_m_s == 0.04), assertion(L.impulse_N_s == 1.5),
    assertion(L.t == 3.06), assertion(L.routed == fault), assertion(L.phase == "p"),
    last(Ds, D), assertion(D.action == surface),
    executive_outcome(S, failure(Cause)),
    assertion(Cause == "contact: east wall at 3.06 s (head)").

test(contact_routed) :-
    mission_text("
mission(c, []).
initial(p).
phase(p, pose(1.0, 0.0, 0.0), [], [reached -> success, target_lost -> failure, fault -> failure,
                                    contact -> back]).
phase(back, pose(0.0, 1.5, 0.0), [], [reached -> success, target_lost -> failure, fault -> failure]).
", M),
    ev(started, 0.0, St), contact_ev(3.0, com, cylinder, C),
    run(M, [St, C], S, Ds, Logs),
    exits(Logs, Es),
    assertion(Es == [p-contact]),
    assertion(S.phase == back),
    last(Ds, D), assertion(D.action == hold), assertion(D.'Y_com' == 1.5),
    member(L, Logs), L.event == contact, !,
    assertion(L.routed == contact).

test(contact_allowed_is_logged_only) :-
    small(M0),
    M = M0.put(contacts, allowed),
    ev(started, 0.0, St), contact_ev(2.0, com, west_wall, C),
    run(M, [St, C], S, Ds, Logs),
    exits(Logs, []),
    assertion(S.phase == p),
    last(Ds, D), assertion(D.action == idle),
    member(L, Logs), L.event == contact, !,
    assertion(L.routed == logged).

test(contact_while_surfacing_keeps_the_first_cause) :-
    small(M),
    ev(started, 0.0, St), E = _{kind: fault, t: 1.0, detail: "thruster"},
    contact_ev(2.0, com, south_wall, C),
    run(M, [St, E, C], S, _, Logs),
    assertion(S.stage == surfacing),
    executive_outcome(S, failure(Cause)),
    assertion(Cause == "p:fault"),
    member(L, Logs), L.event == contact, !,
    assertion(L.routed == logged).

test(eq27_record_on_pose_exit) :-
    % the exit of a pose phase carries sigma, thresholds, the dwell and the best sigma
    small(M),
    ev(started, 0.0, St),
    fix(1.0, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0, Fa),      % sigma_x 0.2: not reached, best
    fix(2.0, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0, Fb),      % sigma_x 0.3: worse
    ev(timer, 5.0, T),                               % no_progress(4) since the best fix
    run(M, [St, Fa, Fb, T], _, _, Logs),
    member(L, Logs), L.event == phase_exit, L.phase == p, !,
    assertion(L.outcome == no_progress),
    assertion(abs(L.sigma.x - 0.3) < 1e-9),
    assertion(abs(L.best_sigma.x - 0.2) < 1e-9),
    assertion(L.sigma_o.x == 0.08), assertion(L.sigma_o.y == 0.08), assertion(L.sigma_o.psi == 0.1),
    assertion(L.dwell == 0), assertion(L.dwell_required == 1).

test(stop_routed_abort) :-
    small(M),
    executive_init(M, S0),
    ev(started, 0.0, St),
    executive_step(S0, St, S1, _, _),
    executive_stop(S1, 2.0, S2, D, Logs),
    exits(Logs, Es),
    assertion(Es == [p-abort]),
    assertion(S2.phase == abort),
    assertion(D.action == surface).

test(stop_unrouted_abort_goes_to_failure_safe_state) :-
    % the sweep phase s does not route abort
    small(M),
    ev(started, 0.0, St), ev(target_lost, 1.0, Tl),
    run(M, [St, Tl], S1, _, _),
    executive_stop(S1, 2.0, S2, D, _),
    assertion(S2.phase == failure),
    assertion(S2.stage == surfacing),
    assertion(D.action == surface),
    executive_outcome(S2, failure(C)),
    assertion(C == "s:abort (not routed)").

test(failure_safe_sequence) :-
    % abort phase surfaces; failure: already surfaced -> safe for 1 s, end
    small(M),
    ev(started, 0.0, St), ev(timer, 10.0, T1), ev(surfaced, 14.0, Sf),
    ev(heartbeat, 14.5, H1), ev(timer, 15.0, T2), ev(ended, 15.1, En),
    run(M, [St, T1, Sf, H1, T2, En], S, Ds, Logs),
    actions(Ds, As),
    assertion(As == [hold, surface, safe, safe, end]),
    nth1(3, Ds, Safe), assertion(Safe.wake_at == 15.0),
    assertion(Safe.depth_com == 0.0),
    executive_outcome(S, O),
    assertion(O == failure("p:no_progress")),
    last(Logs, End),
    assertion(End.event == mission_end), assertion(End.outcome == failure).

test(failure_surfacing_time_limit) :-
    % a fault routed to failure while submerged: surface until surfaced or
    % surface_time_limit_s (60 s, config) -> safe at 61
    small(M),
    assertion(M.surface_time_limit == 60.0),
    ev(started, 0.0, St), ev(fault, 1.0, Fl), ev(heartbeat, 30.0, H),
    ev(timer, 61.0, Tm),
    run(M, [St, Fl, H, Tm], S, Ds, _),
    actions(Ds, As),
    assertion(As == [hold, surface, idle, safe]),
    nth1(2, Ds, D2), assertion(D2.wake_at == 61.0),
    assertion(S.stage == safe).

test(budget_exhausted) :-
    mission_text("
mission(b, [budget(50)]).
initial(s).
phase(s, sweep, [], [target_found -> success, fault -> failure]).
", M),
    ev(started, 10.0, St), ev(heartbeat, 20.0, H), ev(timer, 60.0, T),
    run(M, [St, H, T], S, Ds, Logs),
    nth1(1, Ds, D1), assertion(D1.wake_at == 60.0),
    exits(Logs, Es), assertion(Es == [s-timeout]),
    executive_outcome(S, failure(C)),
    assertion(sub_string(C, 0, _, _, "budget")).

test(heartbeat_before_start_is_idle) :-
    small(M),
    ev(heartbeat, 0.0, H),
    run(M, [H], S, [D], Logs),
    assertion(D.action == idle), assertion(D.wake_at == -1.0),
    assertion(Logs == []), assertion(S.stage == waiting).

test(ended_early_is_failure) :-
    small(M),
    ev(started, 0.0, St), ev(ended, 3.0, En),
    run(M, [St, En], S, [_, none], _),
    executive_outcome(S, failure(_)),
    assertion(executive_finished(S)).

test(ended_while_surfacing_keeps_cause) :-
    % fault routed to failure, then the tactical level ends the run
    small(M),
    ev(started, 0.0, St), ev(fault, 1.0, Fl), ev(ended, 2.0, En),
    run(M, [St, Fl, En], S, _, _),
    executive_outcome(S, O),
    assertion(O == failure("p:fault")).

test(clock_never_goes_back) :-
    % a fix detected at 2.5 arrives after a heartbeat at 3.0: the phase
    % after p is entered at 3.0, not 2.5
    small(M),
    ev(started, 0.0, St), ev(heartbeat, 3.0, Hb),
    fix(2.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, Fx),
    run(M, [St, Hb, Fx], S, _, Logs),
    assertion(S.phase == w),
    assertion(S.entered == 3.0),
    member(L, Logs), L.event == phase_exit, !,
    assertion(L.t == 3.0).

test(fix_detected_before_phase_entry_is_not_evidence) :-
    % p entered at 5.0; a fix detected at 4.0 on the set-point does not
    % reach it (it predates the set-point), one detected at 6.0 does
    small(M),
    ev(started, 5.0, St),
    fix(4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, Old),
    fix(6.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, New),
    run(M, [St, Old, New], _, [_, D1, D2], _),
    assertion(D1.action == idle),
    assertion(D1.phase == "p"),
    assertion(D2.action == idle),       % w is a wait phase: idle
    assertion(D2.phase == "w").

test(unknown_event_kind, [throws(error(domain_error(event_kind, explode), _))]) :-
    small(M),
    executive_init(M, S0),
    executive_step(S0, _{kind: explode, t: 0.0}, _, _, _).

test(event_without_time, [throws(error(existence_error(event_field, t), _))]) :-
    small(M),
    executive_init(M, S0),
    executive_step(S0, _{kind: heartbeat}, _, _, _).

:- end_tests(strategic_executive).
