/*  The usual-message paths of bridge/prolog/schema.pl (encode_usual/2,
    decode_usual/2) against the checked paths they stand in for
    (encode_checked/2, decode_checked/2): on random messages of every
    schema type, valid and not, the usual path either fails (and the
    checked path decides) or gives exactly what the checked path gives:
    the same bytes, the same dict.  And schema_encode/2 and
    schema_decode/2 throw the checked path's own errors.  The compiled
    usual paths (zmq_json_usual/2, zmq_json_usual_decode/2, bridge/c/zmq4pl.c)
    against the Prolog ones (encode_usual_prolog/2; zmq_json_parse/2 with
    decode_usual/2 or decode_checked/2): where the C succeeds, the same
    bytes, the same dict.
*/
:- module(test_schema_usual, []).
:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(random)).
:- use_module(library(time)).
:- use_module('../../bridge/prolog/schema').
:- use_module(library(http/json)).
:- use_module(library(utf8), [utf8_codes//1]).
:- use_module('../../bridge/prolog/zmq', [zmq_json_usual/2, zmq_json_usual_decode/2,
                                          zmq_usual_plans/1]).

:- begin_tests(schema_usual).

%   a random value for a field of Spec: usually a valid one in the form the
%   usual path takes, sometimes one the checked path must convert (an int
%   in a float field, an atom in a string field, a string enum) or refuse
%   (NaN, infinity, a wrong type, a long string, an unknown enum value)
value(float, V) :-
    random_between(0, 19, K),
    (   K < 12 -> random(R), random_between(-8, 8, E), V is (R - 0.5) * 10.0 ** E
    ;   K < 14 -> random_between(-5, 5, V)
    ;   K == 14 -> V is nan
    ;   K == 15 -> V is inf
    ;   K == 16 -> V = "1.5"
    ;   K == 17 -> V = -0.0
    ;   K == 18 -> V = 0.0
    ;   V = 1.0e308
    ).
value(int, V) :-
    random_between(0, 9, K),
    (   K < 8 -> random_between(-1000000, 1000000, V)
    ;   K == 8 -> V = 1.0
    ;   V = true
    ).
value(bool, V) :-
    random_member(V, [true, false, true, false, 1, "true"]).
value(string, V) :-
    random_between(0, 9, K),
    (   K < 5 -> random_member(V, ["", "plain", "with \"quotes\" and \\", "tab\there", "caf\u00e9 \u2603"])
    ;   K < 7 -> random_member(V, [plain_atom, 'caf\u00e9'])
    ;   K == 7 -> schema_limit(max_string, M), N is M + 1, length(Cs, N), maplist(=(0'a), Cs),
                  string_codes(V, Cs)
    ;   K == 8 -> V = 42
    ;   V = "\U0001F600 astral"
    ).
value(enum(Values), V) :-
    random_between(0, 9, K),
    (   K < 7 -> random_member(V, Values)
    ;   K < 9 -> random_member(A, Values), atom_string(A, V)
    ;   V = not_a_value
    ).
value(float_list, V) :-
    random_between(0, 9, K),
    (   K < 7 -> random_between(0, 6, N), length(V, N), maplist([X]>>(random(R), X is R * 3.0), V)
    ;   K == 7 -> V = [1.0, 2, 3.5]
    ;   K == 8 -> V = [1.0, "x"]
    ;   V = 3.0
    ).

%   a random message of Type: every field, sometimes one left out or one
%   more, sometimes a bad seq
message(Type, Dict) :-
    schema_fields(Type, Fields),
    maplist([Name-Spec, Name-V]>>value(Spec, V), Fields, Pairs0),
    random_between(0, 19, K),
    (   K == 0, Pairs0 = [_|Rest] -> Pairs = Rest
    ;   K == 1 -> Pairs = [extra-1.0|Pairs0]
    ;   Pairs = Pairs0
    ),
    (   K == 2 -> Seq = -1 ; K == 3 -> Seq = 1.0 ; random_between(0, 1000000, Seq) ),
    dict_pairs(Dict, _, [type-Type, seq-Seq|Pairs]).

outcome(Goal, Out) :-
    catch(( call(Goal, X) -> Out = ok(X) ; Out = failed ), E, Out = thrown(E)).

same_dict(D1, D2) :-
    dict_pairs(D1, _, P1),
    dict_pairs(D2, _, P2),
    P1 == P2.

test(encode_usual_is_encode_checked, [forall(between(1, 40, _))]) :-
    call_with_time_limit(60, encode_round).      % a hang guard

encode_round :-
    forall(schema_type(Type),
           ( message(Type, Dict),
             outcome(schema:encode_checked(Dict), Checked),
             outcome(schema:encode_usual(Dict), Usual),
             (   Usual == failed
             ->  true
             ;   assertion(Usual == Checked)
             ),
             outcome(schema_encode(Dict), Public),
             assertion(Public =@= Checked)
           )).

%   the received text of a message: the checked encoding of a valid one,
%   or of one with an int in a float field (as another sender may write it)
test(decode_usual_is_decode_checked, [forall(between(1, 40, _))]) :-
    call_with_time_limit(60, forall_encoded(decode_one)).      % a hang guard

decode_one(Bytes, Raw) :-
    usual_as_checked(Raw, Checked),
    outcome(schema_decode(Bytes), Public),
    (   Public = ok(DP), Checked = ok(DC2)
    ->  assertion(same_dict(DP, DC2))
    ;   assertion(Public =@= Checked)
    ).

%   call(Goal, Bytes, Raw) for a random message of every type that the
%   checked encoder takes: its bytes, and what the JSON reader makes of them
forall_encoded(Goal) :-
    forall(schema_type(Type),
           ( message(Type, Dict),
             (   catch(schema:encode_checked(Dict, Bytes), _, fail)
             ->  schema:zmq_json_parse(Bytes, Raw),
                 call(Goal, Bytes, Raw)
             ;   true
             )
           )).

%   a received dict as the JSON reader could give it (atoms as strings),
%   straight from a random message: also a float in an int field, NaN,
%   a missing key and the rest that no encoder would have sent
as_received(V, R) :-
    (   atom(V), V \== true, V \== false -> atom_string(V, R)
    ;   is_list(V) -> maplist(as_received, V, R)
    ;   R = V
    ).

test(decode_usual_is_decode_checked_on_any_dict, [forall(between(1, 40, _))]) :-
    call_with_time_limit(60, raw_round).      % a hang guard

raw_round :-
    forall(schema_type(Type),
           ( message(Type, Dict),
             dict_pairs(Dict, _, Pairs),
             maplist([K-V, K-R]>>as_received(V, R), Pairs, RPairs),
             dict_pairs(Raw, _, RPairs),
             usual_as_checked(Raw, _)
           )).

%   decode_usual/2 of Raw fails or gives what decode_checked/2 gives;
%   Checked is decode_checked/2's outcome
usual_as_checked(Raw, Checked) :-
    outcome(schema:decode_checked(Raw), Checked),
    outcome(schema:decode_usual(Raw), Usual),
    (   Usual == failed
    ->  true
    ;   Usual = ok(DU), Checked = ok(DC)
    ->  assertion(same_dict(DU, DC))
    ;   assertion(Usual == Checked)
    ).

%   the usual paths take the usual messages (else they would only cost)
test(usual_paths_take_the_usual_messages) :-
    D = _{type: directive, seq: 3, action: hold, 'X_com': 1.0, 'Y_com': -2.0,
          psi_com: 0.5, depth_com: 0.4, wake_at: -1.0, phase: "pose1",
          sigma_o_x: 0.08, sigma_o_y: 0.08, sigma_o_psi: 0.1, w_e: 1.0, w_edot: 1.0},
    assertion(schema:encode_usual(D, _)),
    schema:encode_checked(D, B),
    schema:zmq_json_parse(B, Raw),
    assertion(schema:decode_usual(Raw, _)),
    E = _{type: event, seq: 4, kind: fix, t: 17.6, 'X_v': -2.0, 'Y_v': -2.0, 'Xdot': 0.0,
          'Ydot': 0.0, psi: 0.0, r: 0.0, depth: 0.4, detail: ""},
    schema:encode_checked(E, BE),
    schema:zmq_json_parse(BE, RawE),
    assertion(schema:decode_usual(RawE, _)).


%   the C encoder gives the Prolog usual encoder's bytes, or fails
test(compiled_encode_is_prolog_encode, [forall(between(1, 40, _))]) :-
    call_with_time_limit(60, compiled_encode_round).      % a hang guard

compiled_encode_round :-
    forall(schema_type(Type),
           ( message(Type, Dict),
             outcome(zmq_json_usual(Dict), C),
             outcome(schema:encode_usual_prolog(Dict), P),
             (   C == failed
             ->  true
             ;   assertion(C == P)
             )
           )).

%   the Prolog way of a received message: the reader, then the usual or
%   the checked path
prolog_decode(Bytes, Dict) :-
    catch(schema:zmq_json_parse(Bytes, Raw), error(syntax_error(json(Why)), _),
          schema:not_json(Why)),
    (   schema:decode_usual(Raw, D0)
    ->  Dict = D0
    ;   schema:decode_checked(Raw, Dict)
    ).

%   the JSON text of Raw's pairs in a random order with random white space
%   (as another sender may write it), sometimes a pair twice
shuffled_text(Raw, Text) :-
    dict_pairs(Raw, _, Pairs0),
    random_permutation(Pairs0, Pairs1),
    random_between(0, 9, K),
    (   K == 0, Pairs1 = [P|_] -> Pairs = [P|Pairs1] ; Pairs = Pairs1 ),
    maplist([Key-V, Key=V]>>true, Pairs, Eqs),
    with_output_to(string(T0), json_write(current_output, json(Eqs), [width(0)])),
    random_member(Pre, ["", " ", "\n\t"]),
    random_member(Post, ["", " ", "\r\n", " x"]),
    string_concat(Pre, T0, T1),
    string_concat(T1, Post, T2),
    string_codes(T2, Cs),
    phrase(utf8_codes(Cs), Bs),
    string_codes(Text, Bs).

%   the C receive gives the Prolog way's dict, or fails: on the checked
%   encoding of random messages and on the same pairs reordered, repeated,
%   with white space or text after them
test(compiled_decode_is_prolog_decode, [forall(between(1, 40, _))]) :-
    call_with_time_limit(60, forall_encoded(compiled_decode_one)).      % a hang guard

compiled_decode_one(Bytes0, Raw) :-
    shuffled_text(Raw, Bytes1),
    forall(member(Bytes, [Bytes0, Bytes1]), same_decode(Bytes)).

same_decode(Bytes) :-
    outcome(zmq_json_usual_decode(Bytes), C),
    outcome(prolog_decode(Bytes), P),
    (   C == failed
    ->  true
    ;   C = ok(DC), P = ok(DP)
    ->  assertion(same_dict(DC, DP))
    ;   assertion(C == P)
    ).

%   received texts that are not usual messages: the C fails on each, and
%   schema_decode/2 gives the Prolog way's result or error
test(compiled_decode_declines) :-
    E = "\"kind\":\"fix\",\"t\":1.5,\"X_v\":0.0,\"Y_v\":0.0,\"Xdot\":0.0,\"Ydot\":0.0,\"psi\":0.0,\"r\":0.0,\"depth\":0.4,\"detail\":\"\"",
    forall(member(T, ["{~s,\"type\":\"event\",\"seq\":1,\"seq\":1}",     % a repeated key
                      "{~s,\"type\":\"event\",\"seq\":1} {}",          % text after
                      "{~s,\"type\":\"event\",\"seq\":-1}",            % a negative seq
                      "{~s,\"type\":\"event\",\"seq\":1.0}",
                      "{~s,\"type\":\"event\",\"seq\":123456789012345678901234567890}",
                      "{~s,\"type\":\"evento\",\"seq\":1}",
                      "{~s,\"type\":event,\"seq\":1}",
                      "{~s,\"type\":[\"event\"],\"seq\":1}",
                      "{~s,\"seq\":1}",
                      "{~s,\"type\":\"event\",\"seq\":1,\"more\":1}",
                      "{~s,\"type\":\"event\"}",
                      "[{~s,\"type\":\"event\",\"seq\":1}]",
                      "{~s,\"type\":\"event\",\"seq\":1",
                      "{~s,\"type\":\"event\",\"seq\":01}",
                      "{~s,\"type\":\"event\",\"seq\":1,}",
                      "{~s,\"type\":\"event\",\"seq\":1}\u00ff",       % not UTF-8
                      "{}", "", "   "]),
           ( (   sub_string(T, _, _, _, "~s") -> format(string(Text), T, [E]) ; Text = T ),
             assertion(\+ zmq_json_usual_decode(Text, _)),
             outcome(schema_decode(Text), Pub),
             outcome(prolog_decode(Text), P),
             (   Pub = ok(D1), P = ok(D2)
             ->  assertion(same_dict(D1, D2))
             ;   assertion(Pub =@= P)
             )
           )),
    format(string(Big), "{~s,\"type\":\"event\",\"seq\":123456789012345678901234567890}", [E]),
    assertion(schema_decode(Big, _{type: event, seq: 123456789012345678901234567890, kind: fix,
                                   t: 1.5, 'X_v': 0.0, 'Y_v': 0.0, 'Xdot': 0.0, 'Ydot': 0.0,
                                   psi: 0.0, r: 0.0, depth: 0.4, detail: ""})).

%   what the C encoder declines goes the Prolog way: a big seq, a user's
%   float_format
test(compiled_encode_declines) :-
    D = _{type: directive, seq: 3, action: hold, 'X_com': 1.0, 'Y_com': -2.0,
          psi_com: 0.5, depth_com: 0.4, wake_at: -1.0, phase: "pose1",
          sigma_o_x: 0.08, sigma_o_y: 0.08, sigma_o_psi: 0.1, w_e: 1.0, w_edot: 1.0},
    assertion(zmq_json_usual(D, _)),
    Big = D.put(seq, 123456789012345678901234567890),
    assertion(\+ zmq_json_usual(Big, _)),
    schema:encode_usual_prolog(Big, BB),
    assertion(schema_encode(Big, BB)),
    assertion(\+ zmq_json_usual(D.put(extra, 1), _)),
    assertion(\+ zmq_json_usual(D.put(seq, -1), _)),
    assertion(\+ zmq_json_usual(D.put(type, nothing_of_the_schema), _)),
    assertion(\+ zmq_json_usual(D.put('X_com', 1), _)),
    assertion(\+ zmq_json_usual(D.put(phase, pose1), _)),
    assertion(\+ zmq_json_usual(D.put(action, "hold"), _)),
    assertion(\+ zmq_json_usual(D.put(action, jump), _)),
    assertion(\+ zmq_json_usual(42, _)),
    (   current_prolog_flag(float_format, F0) -> true ; F0 = '' ),
    setup_call_cleanup(set_prolog_flag(float_format, '~15g|'),
                       assertion(\+ zmq_json_usual(D, _)),
                       set_prolog_flag(float_format, F0)).

%   the usual paths take the usual messages (else they would only cost)
test(compiled_paths_take_the_usual_messages) :-
    D = _{type: directive, seq: 3, action: hold, 'X_com': 1.0, 'Y_com': -2.0,
          psi_com: 0.5, depth_com: 0.4, wake_at: -1.0, phase: "pose1",
          sigma_o_x: 0.08, sigma_o_y: 0.08, sigma_o_psi: 0.1, w_e: 1.0, w_edot: 1.0},
    zmq_json_usual(D, B),
    schema:encode_usual_prolog(D, BP),
    assertion(B == BP),
    E = "{\"kind\":\"fix\",\"t\":21.6,\"X_v\":-1.8712978166265422,\"Y_v\":-2.0074292597295917,\"Xdot\":0.033658159213306504,\"Ydot\":-0.0004774809156661286,\"psi\":0.0,\"r\":0.0,\"depth\":0.3940782594313773,\"detail\":\"caf\\u00e9 \u00e9\",\"type\":\"event\",\"seq\":4}",
    string_codes(E, Cs), phrase(utf8_codes(Cs), Bs), string_codes(EB, Bs),
    zmq_json_usual_decode(EB, DE),
    prolog_decode(EB, DP),
    assertion(same_dict(DE, DP)),
    assertion(DE.detail == "caf\u00e9 \u00e9").

%   the plans registered in C are the schema's as it is now: after a schema
%   read again without a type (ping) and with a type whose field name is not
%   ASCII (pong's service), the C takes neither (the Prolog paths refuse both)
test(compiled_plans_follow_the_schema, [cleanup(reload_schema)]) :-
    load_changed_schema(no_ping_pong_not_ascii, E0),
    assertion(var(E0)),
    assertion(\+ zmq_json_usual(_{type: ping, seq: 1}, _)),
    assertion(\+ zmq_json_usual_decode("{\"type\":\"ping\",\"seq\":1}", _)),
    assertion(\+ zmq_json_usual(_{type: pong, seq: 1, service: "a", pid: 1}, _)),
    assertion(\+ zmq_json_usual_decode("{\"type\":\"pong\",\"seq\":1,\"service\":\"a\",\"pid\":1}", _)),
    catch(schema_encode(_{type: ping, seq: 1}, _), error(E, _), true),
    assertion(E == bridge_error("unknown message type ping", type)).

%   an enum value that is not an atom (a number in the schema's values): the
%   schema loads as it did before the C (the Prolog paths keep that type)
test(compiled_plans_enum_of_numbers, [cleanup(reload_schema)]) :-
    load_changed_schema(enum_of_numbers, E),
    assertion(var(E)),
    D = _{type: start, seq: 1, mode: lockstep, warp: 1.0, max_sim_time_s: 2.0},
    assertion(\+ zmq_json_usual(D, _)),
    assertion(schema_encode(D, "{\"type\":\"start\",\"seq\":1,\"max_sim_time_s\":2.0,\"mode\":\"lockstep\",\"warp\":1.0}")).

no_ping_pong_not_ascii(S0, S) :-
    del_dict(ping, S0.types, _, Types1),
    Pong = Types1.pong.put(fields, _{'s\u00e9rvice': _{type: "string"}, pid: _{type: "int"}}),
    S = S0.put(types, Types1.put(pong, Pong)).

enum_of_numbers(S0, S) :-
    Start = S0.types.start.put(fields, S0.types.start.fields.put(mode, _{type: "enum", values: [1, "lockstep"]})),
    S = S0.put(types, S0.types.put(start, Start)).

%   load_changed_schema(:Change, -Error): bridge/schema.json read, changed by
%   call(Change, S0, S), S loaded by load_schema/1 (Error its error, unbound
%   if none); reload_schema/0 loads the real one again
load_changed_schema(Change, Error) :-
    schema_json(File),
    setup_call_cleanup(open(File, read, In, [encoding(utf8)]),
                       json_read_dict(In, S0),
                       close(In)),
    call(Change, S0, S),
    tmp_file_stream(text, Tmp, Out),
    json_write_dict(Out, S),
    close(Out),
    catch(schema:load_schema(Tmp), Error, true),
    delete_file(Tmp).

reload_schema :-
    schema_json(File),
    schema:load_schema(File).

schema_json(File) :-
    module_property(schema, file(F)),
    file_directory_name(F, Dir),
    directory_file_path(Dir, '../schema.json', File0),
    absolute_file_name(File0, File).

%   zmq_usual_plans/1's errors; a list it refuses leaves the plans as they were
test(compiled_plans_errors) :-
    catch(zmq_usual_plans(_), error(E1, _), true),
    assertion(E1 == instantiation_error),
    catch(zmq_usual_plans(foo), error(E2, _), true),
    assertion(E2 == type_error(list, foo)),
    catch(zmq_usual_plans([zplan(2, ping, 1, 1, 1, []), x]), error(E3, _), true),
    assertion(E3 == domain_error(zmq_usual_plan, x)),
    catch(zmq_usual_plans([zplan(3, ping, 1, 1, 1, [])]), error(E4, _), true),
    assertion(E4 = domain_error(zmq_usual_plan, _)),
    assertion(zmq_json_usual(_{type: ping, seq: 1}, "{\"type\":\"ping\",\"seq\":1}")).

:- end_tests(schema_usual).
