/*  zmq_float_text/2 (bridge/c/zmq4pl.c) against write/2 and
    atomics_to_string/2 on random and edge doubles.  The driver's log lines (strategic/driver.pl write_log_line/2) against
    library(http/json)'s json_write_dict/3 with width(0), which wrote them
    before: the same bytes for the records of a recorded five_pose and for
    random records; the same error for a record it refuses.  And the
    recorded five_pose's events replayed through the driver's per-event
    work (strategic/testing/event_replay.pl) give the recorded directives.
*/
:- module(test_strategic_loglines, []).
:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(random)).
:- use_module(library(http/json)).
:- use_module('../../strategic/driver').
:- use_module('../../strategic/testing/event_replay').
:- use_module('../../bridge/prolog/zmq', [zmq_float_text/2]).

:- use_module(bridge_test_support, [repo_root/1]).

%   utf8_text(:Goal(+Stream), -Text): what Goal writes on a fresh UTF-8 file
%   stream, read back as UTF-8 text
utf8_text(Goal, Text) :-
    setup_call_cleanup(tmp_file_stream(utf8, F, S),
                       ( call(Goal, S), close(S) ),
                       true),
    call_cleanup(read_file_to_string(F, Text, [encoding(utf8)]), delete_file(F)).

by_driver(D, S) :- write_log_line(S, D).
by_library(D, S) :- json_write_dict(S, D, [width(0)]), nl(S), flush_output(S).

same_line(D) :-
    utf8_text(by_driver(D), A),
    utf8_text(by_library(D), B),
    (   A == B -> true ; format(user_error, "~q~n  ~q~n  ~q~n", [D, A, B]), fail ).

%   the same bytes, or the same error
same_outcome(D) :-
    catch(utf8_text(by_driver(D), A), E1, true),
    catch(utf8_text(by_library(D), B), E2, true),
    (   var(E1), var(E2) -> A == B
    ;   E1 =@= E2
    ).

recording(Evs, Ds) :-
    repo_root(Root),
    directory_file_path(Root, 'tests/data/five_pose_seed1_events.json', F),
    event_replay:read_recording(F, Evs, Ds).

%   the records of the recorded five_pose, as the replay logs them
replay_records(Records) :-
    recording(Evs, Ds),
    setup_call_cleanup(tmp_file_stream(utf8, F, S),
                       ( replay_recording(Evs, Ds, S), close(S) ),
                       true),
    call_cleanup(read_file_to_string(F, Text, [encoding(utf8)]), delete_file(F)),
    split_string(Text, "\n", "", Lines0),
    exclude(==(""), Lines0, Lines),
    maplist([L, R]>>atom_json_dict(L, R, [value_string_as(atom)]), Lines, Records).

random_float(F) :-
    random_between(0, 0xffffffffffffffff, Bits),
    bits_float(Bits, F0),
    (   F0 =:= F0, abs(F0) =< 1.7976931348623157e308 -> F = F0 ; F = 0.5 ).

% a double from its 64 bits (sign, exponent, fraction)
bits_float(Bits, F) :-
    Sign is Bits >> 63, E is (Bits >> 52) /\ 0x7ff, M is Bits /\ 0xfffffffffffff,
    (   E =:= 0x7ff -> F = nan
    ;   E =:= 0 -> F0 is M * 2.0** -1074
    ;   F0 is (M + 2**52) * 2.0**(E - 1075)
    ),
    (   F == nan -> true ; Sign =:= 1 -> F is -F0 ; F = F0 ).

random_text(T) :-
    random_between(0, 6, N),
    length(Cs, N),
    maplist(random_code, Cs),
    (   maybe -> atom_codes(T, Cs) ; string_codes(T, Cs) ).

random_code(C) :-
    random_member(Kind, [ascii, ascii, ascii, low, special, wide, wide, surrogate]),
    (   Kind == ascii -> random_between(0x20, 0x7e, C)
    ;   Kind == low -> random_between(1, 0x1f, C)
    ;   Kind == special -> random_member(C, [0'", 0'\\, 0'/, 0'<, 0x7f, 0xa0, 0xff])
    ;   Kind == wide -> random_between(0x100, 0x10fff, C)
    ;   random_between(0xd800, 0xdfff, C)          % a lone surrogate
    ).

random_value(Depth, V) :-
    random_member(Kind, [float, float, int, bigint, word, text, dict, list]),
    (   Kind == float -> random_float(V)
    ;   Kind == int -> random_between(-1000, 1000, V)
    ;   Kind == bigint -> Hi is 1 << 80, random_between(0, Hi, V0), V is -V0
    ;   Kind == word -> random_member(V, [true, false, null, reached, pose1, '', 'X_v'])
    ;   Kind == text -> random_text(V)
    ;   Kind == dict, Depth < 2 -> D1 is Depth + 1, random_dict(D1, V)
    ;   Kind == list -> V = [1, 2.5]
    ;   V = 0.0
    ).

random_dict(Depth, D) :-
    random_between(0, 6, N),
    length(Is, N),
    foldl(random_pair(Depth), Is, [], Pairs),
    dict_pairs(D, _, Pairs).

random_pair(Depth, _, Ps, [K-V|Ps]) :-
    repeat, random_text(K0), atom_string(K, K0), \+ memberchk(K-_, Ps), !,
    random_value(Depth, V).

:- begin_tests(strategic_loglines).

test(five_pose_records_same_bytes) :-
    replay_records(Records),
    length(Records, N),
    assertion(N == 18),
    assertion(maplist(same_line, Records)).

test(special_values_same_bytes) :-
    forall(member(V, [0.0, -0.0, 1.0e10, 1.0e15, 1.0e16, 1.0e-5, 1.0e-4, 0.1, 5.0e-324,
                      1.7976931348623157e308, -2.9424899719028926e-5, 166.35000000000002,
                      0, -1, 123456789012345678901234567890, true, false, null, '', "",
                      "a</b", 'a"b', "back\\slash", "tab\there", "\u00e9t\u00e9", "\U0001F600",
                      _{}, _{a: _{}}, _{x: 1, 'Y': 2, '_': 3}]),
           assertion(same_line(_{event: fault, v: V}))).

test(random_records_same_bytes) :-
    set_random(seed(20261216)),
    forall(between(1, 3000, _),
           ( random_dict(0, D), assertion(same_outcome(D)) )).

test(random_floats_same_bytes) :-
    set_random(seed(7)),
    forall(between(1, 20000, _),
           ( random_float(F), assertion(same_line(_{t: F})) )).

test(refused_record_same_error) :-
    forall(member(D, [_{t: _}, _{t: foo(1)}, _{t: [a|_]}]),
           ( catch(utf8_text(by_library(D), _), E1, true),
             catch(utf8_text(by_driver(D), _), E2, true),
             assertion(nonvar(E1)),
             assertion(E1 =@= E2) )).

test(not_at_line_start_same_bytes) :-
    D = _{event: phase_enter, t: 1.5, phase: dive},
    utf8_text([S]>>(write(S, x), write_log_line(S, D)), A),
    utf8_text([S]>>(write(S, x), by_library(D, S)), B),
    assertion(A == B).

test(replay_gives_the_recorded_directives) :-
    recording(Evs, Ds),
    length(Evs, NE), assertion(NE == 42),
    open_null_stream(Null),
    call_cleanup(replay_recording(Evs, Ds, Null), close(Null)).

test(replay_detects_a_changed_directive, [throws(error(replay_mismatch(_), _))]) :-
    recording(Evs, [D0, D1|Ds]),
    sub_string(D1, 0, _, 1, D1a),
    string_concat(D1a, " }", D1b),
    open_null_stream(Null),
    call_cleanup(replay_recording(Evs, [D0, D1b|Ds], Null), close(Null)).

:- end_tests(strategic_loglines).

:- begin_tests(zmq_float_text).

float_same(F) :-
    zmq_float_text(F, T),
    format(string(W), "~w", [F]),
    atomics_to_string([F], A),
    (   T == W, T == A -> true ; format(user_error, "~q: ~q ~q ~q~n", [F, T, W, A]), fail ).

test(random_bit_patterns) :-
    set_random(seed(11235)),
    forall(between(1, 200000, _),
           (   random_between(0, 0xffffffffffffffff, B),
               bits_float(B, F),
               (   float(F), F =:= F, abs(F) =< 1.7976931348623157e308
               ->  assertion(float_same(F))
               ;   true
               )
           )).

test(decades_and_layout_edges) :-
    forall(( between(-325, 308, E), catch(X is 10.0**E, _, fail), float(X),
             member(M, [1.0, 1.5, 2.9424899719028926, 9.999999999999998, 3.3]),
             catch(F0 is X*M, _, fail), float(F0), abs(F0) =< 1.7976931348623157e308,
             NF0 is -F0, member(F, [F0, NF0]) ),
           assertion(float_same(F))),
    forall(member(F, [0.0, -0.0, 5.0e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
                      0.1, 0.0001, 1.0e-5, 123456789012345.0, 1.0e15, 1234567890123456.8,
                      1.2345678901234568e17, 9007199254740993.0, 166.35000000000002]),
           assertion(float_same(F))).

test(declines_what_is_not_a_finite_float) :-
    Inf is inf, NaN is nan, NInf is -inf,
    forall(member(X, [1, 0, 123456789012345678901234567890, Inf, NInf, NaN, a, "1.5", _]),
           assertion(\+ zmq_float_text(X, _))).

:- end_tests(zmq_float_text).
