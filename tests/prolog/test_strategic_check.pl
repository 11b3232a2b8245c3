/*  The strategic level's code and the bridge's Prolog side pass
    SWI-Prolog's check/0: no undefined predicate, no trivial failure, no
    bad format template, no redefined system predicate.  (run.pl is left
    out: loading it runs its main; its predicates are library(main)'s and
    the modules below.)
*/
:- module(test_strategic_check, []).
:- use_module(library(plunit)).
:- use_module(library(check)).
:- use_module(library(time)).
:- use_module('../../strategic/search_paths').
:- use_module(phoenix(strategic/mission)).
:- use_module(phoenix(strategic/executive)).
:- use_module(phoenix(strategic/driver)).
:- use_module(phoenix(strategic/paths)).
:- use_module(phoenix(strategic/console)).
:- use_module(phoenix(strategic/tank)).
:- use_module(phoenix(strategic/error_text)).
:- use_module(phoenix(bridge/prolog/bridge_client)).

:- dynamic found/2.

:- begin_tests(strategic_check).

test(check_finds_nothing) :-
    retractall(found(_, _)),
    setup_call_cleanup(
        asserta((user:message_hook(T, K, _) :-
                     memberchk(K, [warning, error]), assertz(test_strategic_check:found(K, T)), fail),
                Ref),
        call_with_time_limit(300, check),      % a hang guard
        erase(Ref)),
    findall(K-T, found(K, T), Found),
    assertion(Found == []).

:- end_tests(strategic_check).

:- begin_tests(strategic_text).

test(tank_string) :-
    tank_string("-3.04, 2.96,-3,3, 0.5", T),
    assertion(T == tank(-3.04, 2.96, -3, 3, 0.5)).

test(tank_string_with_the_cylinder_radius) :-
    tank_string("-3.04,2.96,-3,3,0.5,0.25", T),
    assertion(T == tank(-3.04, 2.96, -3, 3, 0.5, 0.25)).

test(tank_string_refused, [forall(member(S, ["1,2,3", "-3,x,1,2,0.5", "1,0,-1,1,0.5", "0,1,-1,1,-0.1",
                                             "0,1,-1,1,0.5,0", "0,1,-1,1,0.5,0.2,9"])),
                           throws(error(domain_error(tank_text, S), _))]) :-
    tank_string(S, _).

test(error_text_of_iso_and_bridge_errors) :-
    error_text(error(existence_error(procedure, foo/1), context(bar/0, _)), T1),
    assertion(sub_string(T1, _, _, _, "foo/1")),
    error_text(error(domain_error(tank_text, "1,2"), _), T2),
    assertion(sub_string(T2, _, _, _, "expected five or six numbers")),
    error_text(something_odd(1), T3),
    assertion(T3 == "something_odd(1)").

:- end_tests(strategic_text).
