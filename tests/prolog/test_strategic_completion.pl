/*  Tests of eq 27 (Marco & Healey section 7) on synthetic fix sequences.
    Expected values are computed by hand in the comments.
*/
:- module(test_strategic_completion, []).
:- use_module(library(plunit)).
:- use_module('../../strategic/completion').

paper(completion{sigma_x: 0.08, sigma_y: 0.08, sigma_psi: 0.1,
                 w_e: 1.0, w_edot: 1.0, dwell: 1}).

fix(X, Y, Xd, Yd, Psi, R, _{kind: fix, t: 0.0, 'X_v': X, 'Y_v': Y,
                           'Xdot': Xd, 'Ydot': Yd, psi: Psi, r: R}).

close_to(A, B) :- abs(A - B) < 1.0e-9.

:- begin_tests(strategic_completion).

test(defaults_from_config_file) :-
    % config/mission_defaults.json holds the section 7 values
    completion_defaults(C),
    paper(P),
    assertion(C == P).

test(sigma_hand_computed) :-
    % e = (2.13-2.10, -2.13+2.15, 0-0.05) = (0.03, 0.02, -0.05)
    % edot = (-0.01, 0.02, -0.01)  ->  sigma = (0.04, 0.04, 0.06)
    paper(C),
    fix(2.10, -2.15, 0.01, -0.02, 0.05, 0.01, F),
    pose_sigma(pose(2.13, -2.13, 0.0), F, C, S),
    assertion(close_to(S.x, 0.04)),
    assertion(close_to(S.y, 0.04)),
    assertion(close_to(S.psi, 0.06)),
    assertion(sigma_below(S, C)).

test(weights_scale_the_terms) :-
    % w_e = 2, w_edot = 3: sigma_x = 2*0.03 + 3*0.01 = 0.09
    paper(C0), C = C0.put(_{w_e: 2.0, w_edot: 3.0}),
    fix(2.10, -2.13, 0.01, 0.0, 0.0, 0.0, F),
    pose_sigma(pose(2.13, -2.13, 0.0), F, C, S),
    assertion(close_to(S.x, 0.09)).

test(passing_through_too_fast_not_reached) :-
    % on the set-point (e = 0) but moving at 0.15 m/s: sigma_x = 0.15 > 0.08
    paper(C),
    fix(2.13, -2.13, 0.15, 0.0, 0.0, 0.0, F),
    pose_sigma(pose(2.13, -2.13, 0.0), F, C, S),
    assertion(close_to(S.x, 0.15)),
    completion_update(C, S, 0, D, R),
    assertion(D == 0), assertion(R == false).

test(one_axis_not_settled) :-
    % X, Y fine, heading off by 0.2 rad: sigma_psi = 0.2 > 0.1
    paper(C),
    fix(2.13, -2.13, 0.0, 0.0, 0.2, 0.0, F),
    pose_sigma(pose(2.13, -2.13, 0.0), F, C, S),
    assertion(\+ sigma_below(S, C)).

test(threshold_is_strict) :-
    % sigma_x exactly 0.08 is not below 0.08 (0.05 + 0.03 in binary is
    % not exact, so build the sigma directly)
    paper(C),
    assertion(\+ sigma_below(sigma{x: 0.08, y: 0.0, psi: 0.0}, C)),
    assertion(sigma_below(sigma{x: 0.0799, y: 0.0, psi: 0.0}, C)).

test(heading_error_wraps) :-
    % psi_com = 3.1316, psi = -3.1316: 6.2632 - 2 pi = -0.019985..
    paper(C),
    fix(0.0, 0.0, 0.0, 0.0, -3.1316, 0.0, F),
    pose_sigma(pose(0.0, 0.0, 3.1316), F, C, S),
    assertion(close_to(S.psi, 2*pi - 6.2632)).

test(wrap_angle_range) :-
    wrap_angle(3*pi, A), assertion(close_to(A, pi)),
    wrap_angle(-pi, B), assertion(close_to(B, pi)),
    wrap_angle(0.5, C), assertion(close_to(C, 0.5)),
    wrap_angle(-7.0, D), assertion(close_to(D, -7.0 + 2*pi)).

test(dwell_needs_consecutive_fixes) :-
    % dwell 3: in, in, out, in, in, in -> reached only at the 6th fix
    paper(C0), C = C0.put(dwell, 3),
    In = sigma{x: 0.01, y: 0.01, psi: 0.01},
    Out = sigma{x: 0.2, y: 0.01, psi: 0.01},
    foldl([S, D0-Rs0, D-[R|Rs0]]>>completion_update(C, S, D0, D, R),
          [In, In, Out, In, In, In], 0-[], _-Rev),
    reverse(Rev, Rs),
    assertion(Rs == [false, false, false, false, false, true]).

test(progress_measure_worst_axis) :-
    % max(0.16/0.08, 0.04/0.08, 0.05/0.1) = 2.0
    paper(C),
    progress_measure(sigma{x: 0.16, y: 0.04, psi: 0.05}, C, M),
    assertion(close_to(M, 2.0)).

test(override_in_degrees) :-
    paper(C0),
    completion_override([sigma_psi(deg(5)), dwell(2)], C0, C),
    assertion(close_to(C.sigma_psi, 5*pi/180)),
    assertion(C.dwell == 2).

test(missing_fix_field, [throws(error(existence_error(fix_field, 'Ydot'), _))]) :-
    paper(C),
    pose_sigma(pose(0.0, 0.0, 0.0), _{'X_v': 0.0, 'Y_v': 0.0, 'Xdot': 0.0,
                                     psi: 0.0, r: 0.0}, C, _).

:- end_tests(strategic_completion).
