/*  Tests of the mission validator on large and deep files
    (strategic/mission.pl, mission_parameter/2's limits): each is read and
    accepted, or refused with the file and the line at fault, by a bounded
    amount of work.  The files are made here, in a temporary folder.  How
    long they take is measured by strategic/bench_validate.pl, not here.
*/
:- module(test_strategic_limits, []).
:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(readutil)).
:- use_module(library(time)).
:- use_module('../../strategic/mission').

:- prolog_load_context(directory, D), asserta(here(D)).

five_pose_text(Text) :-
    here(D), format(atom(F), '~w/../../missions/five_pose.pl', [D]),
    read_file_to_string(F, Text, []).

%   with_file(+Writer, -File, :Goal): File made by call(Writer, Stream),
%   removed after Goal; the whole within 120 s (a hang guard, not a
%   speed goal: the validator's speed is benchmarked).
:- meta_predicate with_file(1, -, 0).
with_file(Writer, File, Goal) :-
    call_with_time_limit(120,
        ( tmp_file_stream(text, File, S),
          call_cleanup(call(Writer, S), close(S)),
          call_cleanup(Goal, delete_file(File)) )).

errors_of(File, LMs) :-
    default_tank(Tank),
    mission_check(File, Tank, M, Errs),
    assertion(var(M)),
    assertion(forall(member(mission_error(F, _, _), Errs), F == File)),
    findall(L-Msg, member(mission_error(_, L, Msg), Errs), LMs).

has(LMs, Line, Sub) :-
    member(Line-Msg, LMs),
    sub_string(Msg, _, _, _, Sub), !.

repeat_text(_, 0) :- !.
repeat_text(Goal, N) :- call(Goal), N1 is N - 1, repeat_text(Goal, N1).

:- begin_tests(strategic_limits).

test(five_pose_after_many_comment_lines_is_valid) :-
    five_pose_text(T),
    with_file([S]>>( repeat_text(format(S, "% a comment line of the padding~n", []), 200000),
                     write(S, T) ),
              F,
              ( default_tank(Tank), validate_mission(F, Tank, M),
                assertion(M.name == five_pose),
                member(P, M.phases), P.name == pose1, !,
                assertion(P.line =:= 200000 + 27) )).         % five_pose.pl puts pose1 on line 27

test(a_term_nested_very_deep_is_refused_at_its_line) :-
    with_file([S]>>( format(S, "mission(deep, []).~ninitial(p1).~nphase(p1, ", []),
                     repeat_text(write(S, 'f('), 200000), write(S, x),
                     repeat_text(write(S, ')'), 200000),
                     format(S, ", [], [reached -> success]).~n", []) ),
              F,
              ( errors_of(F, E),
                assertion(has(E, 3, "cannot read")) )).

test(a_very_long_option_list_is_refused_unchecked_at_its_clauses_line) :-
    with_file([S]>>( format(S, "mission(big, []).~ninitial(p1).~nphase(p1, wait(1),~n  [", []),
                     repeat_text(write(S, 'o(1), '), 100000),
                     format(S, "o(1)],~n  [reached -> success, fault -> failure]).~n", []) ),
              F,
              ( errors_of(F, E),
                % longer than max_located_chars: the error is at the clause's first line
                assertion(E = [3-_]),
                assertion(has(E, 3, "phase option list has 100,001 elements, more than 64")) )).

test(reading_stops_after_max_clauses) :-
    mission_parameter(max_clauses, Max),
    with_file([S]>>( format(S, "mission(many, []).~ninitial(p0).~n", []),
                     forall(between(0, Max, I),
                            ( I1 is I + 1,
                              format(S, "phase(p~w, wait(1), [], [reached -> p~w, fault -> failure]).~n", [I, I1]) )) ),
              F,
              ( errors_of(F, E),
                Line is Max + 1,                  % the clause after Max: mission, initial, Max-2 phases
                assertion(has(E, Line, "more than 2,000 clauses")),
                assertion(\+ ( member(L-_, E), L > Line )) )).

test(reading_stops_after_max_errors) :-
    mission_parameter(max_errors, Max),
    N is 3 * Max,
    with_file([S]>>repeat_text(format(S, "a b.~n", []), N), F,
              ( errors_of(F, E),
                length(E, Len),
                assertion(Len =< Max + 1),
                assertion(has(E, _, "errors: reading stopped here")) )).

test(a_file_larger_than_max_file_bytes_is_refused_unread) :-
    mission_parameter(max_file_bytes, Max),
    five_pose_text(T),
    with_file([S]>>( write(S, T), Pad is Max // 64 + 1,
                     repeat_text(format(S, "%~62c~n", [0'x]), Pad) ),
              F,
              ( errors_of(F, E),
                assertion(E = [1-_]),
                assertion(has(E, 1, "more than the 10,485,760 a mission file may have")) )).

test(a_message_quoting_a_large_term_is_cut) :-
    mission_parameter(max_message_chars, Max),
    with_file([S]>>( format(S, "mission(m, []).~ninitial(p1).~nphase(p1, ", []),
                     write(S, 'g(['), repeat_text(write(S, 'abcdefgh, '), 5000), write(S, 'z])'),
                     format(S, ", [], [reached -> success, fault -> failure]).~n", []) ),
              F,
              ( errors_of(F, E),
                assertion(has(E, 3, "unknown command")),
                forall(member(_-M, E), ( string_length(M, L), assertion(L =< Max + 4) )) )).

:- end_tests(strategic_limits).
