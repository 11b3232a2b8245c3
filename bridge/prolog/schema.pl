:- module(schema,
          [ schema_check/1,           % +Dict
            schema_encode/2,          % +Dict, -Bytes
            schema_decode/2,          % +Bytes, -Dict
            schema_type/1,            % ?Type
            schema_reply_type/2,      % +RequestType, -ReplyType
            schema_fields/2,          % +Type, -Fields (list of Name-Spec)
            schema_limit/2            % ?Name, ?Value
          ]).
:- use_module(library(http/json)).
:- use_module(library(error)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(zmq, [zmq_json_parse/2, zmq_float_text/2, zmq_usual_plans/1,
                    zmq_json_usual/2, zmq_json_usual_decode/2]).

% Arithmetic and comparisons compiled to virtual-machine instructions
% rather than calls of is/2, =</2, ... (the per-character checks of a
% message's strings run on every message).  The flag holds for this file
% only; the results and errors are the same.
:- set_prolog_flag(optimise, true).

/** <module> The message schema, Prolog side

Reads bridge/schema.json (the one declaration of every message that crosses
a process boundary; bridge/schema.py reads the same file) once, when this
module is loaded, and checks, encodes and decodes messages.

A message is a dict `_{type: T, seq: N, ...fields}` with exactly the fields
that T declares.  In Prolog form:

  | schema type | Prolog value (decode gives)   | accepted on encode          |
  |-------------|-------------------------------|-----------------------------|
  | `type`      | atom                          | atom                        |
  | `seq`       | integer >= 0                  | integer >= 0                |
  | float       | float (finite)                | finite number (ints too)    |
  | int         | integer                       | integer                     |
  | bool        | `true` or `false`             | `true` or `false`           |
  | string      | string                        | string or atom              |
  | enum        | atom                          | atom or string              |
  | float_list  | list of floats (finite)       | list of finite numbers      |

Every violation throws error(bridge_error(Reason, Field), _): Reason is a
string in words, Field the offending key as an atom ('' when the message as
a whole is wrong).  Strings are at most `max_string` characters, lists at
most `max_list` items, and an encoded message at most `max_message_bytes`
bytes.  Decoding is zmq_json_parse/2 (a strict RFC 8259 reader in C, about
ten times cheaper than json_read_dict/3) on the received bytes: nothing
received is ever called.  It refuses NaN, Infinity, numbers beyond the float
range, leading zeros, raw control characters in strings, lone surrogates,
trailing text and duplicate keys (Python's json.loads keeps the last of
duplicate keys; the Prolog side refuses the message).

The usual message (every value already in its field's form) is encoded,
and received (read and checked), in one C call each (zmq_json_usual/2,
zmq_json_usual_decode/2, with the types' plans usual_plan/2 registered
when the schema is read): the same bytes and dicts as the Prolog usual
paths, which take whatever the C declines (and everything with
PHOENIX_PROLOG_COMPILED=0); the checked paths then name what is wrong.
*/

:- dynamic
    msg_type/2,                 % Type, ReplyType or none
    type_fields/3,              % Type, [Name-Spec], NKeys (fields+2)
    type_plan/4,                % Type, Template, Seq, [field(Name, Spec, Var, Prefix)]
    decode_plan/5,              % Type, Received, Seq, Decoded, [check(Spec, In, Out)]
    usual_plan/2,               % Type, zplan(NKeys, Type, MaxBytes, MaxString, MaxList, Fields)
    limit/2.                    % Name, Value

%   usual_compiled: the usual message is encoded, and received, in C
%   (zmq_json_usual/2, zmq_json_usual_decode/2 of bridge/c/zmq4pl.c, with
%   the plans of usual_plan/2), the Prolog paths taking what the C
%   declines; not when the environment has PHOENIX_PROLOG_COMPILED=0 (read
%   once, when this file loads), which leaves the Prolog paths alone (the
%   reference: the same bytes and dicts, tests/prolog/test_schema_usual.pl)
:- dynamic usual_compiled/0.
:- retractall(usual_compiled),
   (   getenv('PHOENIX_PROLOG_COMPILED', '0')
   ->  true
   ;   assertz(usual_compiled)
   ).

schema_file(File) :-
    prolog_load_context(directory, Dir),
    directory_file_path(Dir, '../schema.json', File0),
    absolute_file_name(File0, File).

:- schema_file(File),
   nb_setval(schema_file_at_load, File).

%!  load_schema(+File) is det.
%
%   Read the schema file and replace the facts msg_type/2, type_fields/3
%   and limit/2.  Called once when the module loads.

load_schema(File) :-
    setup_call_cleanup(open(File, read, In, [encoding(utf8)]),
                       json_read_dict(In, Schema, [value_string_as(atom)]),
                       close(In)),
    retractall(msg_type(_, _)),
    retractall(type_fields(_, _, _)),
    retractall(type_plan(_, _, _, _)),
    retractall(decode_plan(_, _, _, _, _)),
    retractall(usual_plan(_, _)),
    retractall(limit(_, _)),
    forall(member(L, [max_message_bytes, max_string, max_list]),
           ( get_dict(L, Schema, V), integer(V), V > 0
           ->  assertz(limit(L, V))
           ;   domain_error(schema_limit, L)
           )),
    dict_pairs(Schema.types, _, Types),
    forall(member(Type-Spec, Types), assert_type(Type, Spec)),
    findall(Plan, usual_plan(_, Plan), Plans),
    zmq_usual_plans(Plans).

assert_type(Type, Spec) :-
    (   get_dict(reply, Spec, Reply) -> true ; Reply = none ),
    dict_pairs(Spec.fields, _, FieldPairs),
    maplist(field_spec(Type), FieldPairs, Fields),
    length(Fields, N0),
    N is N0 + 2,
    assertz(msg_type(Type, Reply)),
    assertz(type_fields(Type, Fields, N)),
    assert_plan(Type, Fields).

%   assert_plan(+Type, +Fields): the type_plan/4 fact of Type, which the
%   usual message takes in encode_usual/2 and decode_usual/2: Template a
%   dict with exactly the keys of Type (type: Type, seq: Seq, a variable
%   per field), so that one unification with a message checks its keys
%   and gives its values; the fields in schema order, each with the text
%   `,"Name":` that precedes its value in an encoded message.
%   Also the decode_plan/5 fact that decode_usual/2 takes: Received a
%   dict with the keys of Type (type a variable: the received string),
%   Decoded the dict it decodes to (type: Type), and a check(Spec, In, Out)
%   per field in schema order, In the field's variable in Received and Out
%   in Decoded: the same variable but for an enum (a string received, an
%   atom decoded).
assert_plan(Type, Fields) :-
    maplist(plan_field, Fields, Plan, Pairs),
    dict_pairs(Template, _, [type-Type, seq-Seq|Pairs]),
    assertz(type_plan(Type, Template, Seq, Plan)),
    maplist(decode_field_plan, Fields, Checks, InPairs, OutPairs),
    dict_pairs(Received, _, [type-_, seq-DSeq|InPairs]),
    dict_pairs(Decoded, _, [type-Type, seq-DSeq|OutPairs]),
    assertz(decode_plan(Type, Received, DSeq, Decoded, Checks)),
    length(Fields, N0),
    N is N0 + 2,
    maplist(c_field, Fields, CFields),
    maplist(limit, [max_message_bytes, max_string, max_list], [MaxB, MaxS, MaxL]),
    assertz(usual_plan(Type, zplan(N, Type, MaxB, MaxS, MaxL, CFields))).

%   the plan's f(Name, Kind, Values) of a field (zmq_usual_plans/1)
c_field(Name-enum(Values), f(Name, enum, Values)) :- !.
c_field(Name-Kind, f(Name, Kind, [])).

decode_field_plan(Name-Spec, check(Spec, In, Out), Name-In, Name-Out) :-
    (   Spec = enum(_) -> true ; Out = In ).

plan_field(Name-Spec, field(Name, Spec, V, Prefix), Name-V) :-
    atomics_to_string([",\"", Name, "\":"], Prefix).

field_spec(Type, Name-FSpec, Name-Spec) :-
    get_dict(type, FSpec, Kind),
    (   Kind == enum
    ->  get_dict(values, FSpec, Values),
        Spec = enum(Values)
    ;   memberchk(Kind, [float, int, bool, string, float_list])
    ->  Spec = Kind
    ;   domain_error(schema_field_type, Type/Name/Kind)
    ).

:- nb_getval(schema_file_at_load, File),
   load_schema(File).


                 /*******************************
                 *           QUERIES            *
                 *******************************/

%!  schema_type(?Type) is nondet.
%
%   Type is a declared message type (an atom).

schema_type(Type) :-
    msg_type(Type, _).

%!  schema_reply_type(+RequestType, -ReplyType) is semidet.
%
%   ReplyType is the declared reply of RequestType; fails if RequestType is
%   not a request (declares no reply).

schema_reply_type(Type, Reply) :-
    msg_type(Type, Reply0),
    Reply0 \== none,
    Reply = Reply0.

%!  schema_fields(+Type, -Fields) is semidet.
%
%   Fields is the list Name-Spec of the declared fields of Type (besides
%   type and seq), Spec one of float, int, bool, string, float_list or
%   enum(Values) with Values a list of atoms.

schema_fields(Type, Fields) :-
    type_fields(Type, Fields, _).

%!  schema_limit(?Name, ?Value) is nondet.
%
%   The schema's limits: max_message_bytes (bytes), max_string
%   (characters), max_list (items).

schema_limit(Name, Value) :-
    limit(Name, Value).


                 /*******************************
                 *            CHECK             *
                 *******************************/

bridge_error(Reason, Field) :-
    throw(error(bridge_error(Reason, Field), _)).

%!  schema_check(+Dict) is det.
%
%   Check the Prolog form of a message (the rules of the "accepted on
%   encode" column above).  Throws error(bridge_error(Reason, Field), _).

schema_check(Dict) :-
    envelope(Dict, Fields, encode),
    forall(member(Name-Spec, Fields),
           ( get_dict(Name, Dict, V),
             check_value(Spec, V, Name, encode, _)
           )).

% envelope(+Dict, -Fields, +Mode): type, seq, and exactly the declared keys.
envelope(Dict, Fields, Mode) :-
    (   is_dict(Dict)
    ->  true
    ;   bridge_error("message is not a JSON object", '')
    ),
    (   get_dict(type, Dict, T)
    ->  true
    ;   bridge_error("missing field type", type)
    ),
    (   type_name(Mode, T, Type),
        type_fields(Type, Fields, NKeys)
    ->  true
    ;   format(string(R), "unknown message type ~q", [T]),
        bridge_error(R, type)
    ),
    (   get_dict(seq, Dict, Seq)
    ->  true
    ;   bridge_error("missing field seq", seq)
    ),
    (   integer(Seq), Seq >= 0
    ->  true
    ;   bridge_error("seq is not a non-negative integer", seq)
    ),
    (   dict_pairs(Dict, _, Pairs),
        length(Pairs, NKeys),
        forall(member(Name-_, Fields), get_dict(Name, Dict, _))
    ->  true
    ;   forall(member(Name-_, Fields),
               (   get_dict(Name, Dict, _)
               ->  true
               ;   format(string(R), "missing field ~w for ~w", [Name, Type]),
                   bridge_error(R, Name)
               )),
        dict_pairs(Dict, _, Pairs1),
        member(K-_, Pairs1),
        K \== type, K \== seq,
        \+ memberchk(K-_, Fields)
    ->  format(string(R), "unexpected field ~w for ~w", [K, Type]),
        bridge_error(R, K)
    ).

type_name(encode, T, T) :- atom(T).
type_name(decode, T, Type) :- string(T), atom_string(Type, T).

%!  check_value(+Spec, +Value, +Field, +Mode, -Normalised) is det.
%
%   Mode is encode (Prolog form) or decode (as json_read_dict/3 gives it).

check_value(float, V, F, _, X) :-
    !,
    (   number(V)
    ->  to_float(V, F, X)
    ;   wrong_type("a number", V, F)
    ).
check_value(int, V, F, _, V) :-
    !,
    (   integer(V) -> true ; wrong_type("an integer", V, F) ).
check_value(bool, V, F, _, V) :-
    !,
    (   ( V == true ; V == false ) -> true ; wrong_type("a boolean", V, F) ).
check_value(string, V, F, Mode, S) :-
    !,
    (   string(V)
    ->  S0 = V
    ;   Mode == encode, atom(V)
    ->  atom_string(V, S0)
    ;   wrong_type("a string", V, F)
    ),
    S = S0,
    string_length(S, Len),
    within_limit(max_string, Len, "string longer than ~d characters", F).
check_value(enum(Values), V, F, Mode, A) :-
    !,
    (   Mode == encode, atom(V)
    ->  A = V
    ;   string(V)
    ->  atom_string(A, V)
    ;   A = '$not_an_enum'
    ),
    (   memberchk(A, Values)
    ->  true
    ;   format(string(R), "expected one of ~w, got ~q", [Values, V]),
        bridge_error(R, F)
    ).
check_value(float_list, V, F, _, L) :-
    !,
    (   is_list(V)
    ->  true
    ;   wrong_type("a list of numbers", V, F)
    ),
    length(V, N),
    within_limit(max_list, N, "list longer than ~d items", F),
    maplist(list_item(F), V, L).

%   within_limit(+Limit, +N, +Format, +Field): N is at most the schema's
%   Limit, else bridge_error(Format with the limit, Field)
within_limit(Limit, N, Fmt, F) :-
    limit(Limit, Max),
    (   N =< Max
    ->  true
    ;   format(string(R), Fmt, [Max]),
        bridge_error(R, F)
    ).

list_item(F, V, X) :-
    (   number(V)
    ->  to_float(V, F, X)
    ;   format(string(R), "list item is not a number: ~q", [V]),
        bridge_error(R, F)
    ).

% to_float(+Number, +Field, -Float): a finite float, or bridge_error.
to_float(V, F, X) :-
    (   float(V)
    ->  float_class(V, C),
        (   ( C == nan ; C == infinite )
        ->  bridge_error("number is not finite", F)
        ;   X = V
        )
    ;   catch(X is float(V), error(evaluation_error(_), _),
              bridge_error("number is out of the float range", F))
    ).

wrong_type(Expected, V, F) :-
    value_kind(V, Kind),
    format(string(R), "expected ~w, got ~w", [Expected, Kind]),
    bridge_error(R, F).

value_kind(V, Kind) :-
    (   var(V) -> Kind = "an unbound variable"
    ;   integer(V) -> Kind = "an integer"
    ;   float(V) -> Kind = "a float"
    ;   string(V) -> Kind = "a string"
    ;   V == null -> Kind = "null"
    ;   ( V == true ; V == false ) -> Kind = "a boolean"
    ;   atom(V) -> Kind = "an atom"
    ;   is_dict(V) -> Kind = "an object"
    ;   is_list(V) -> Kind = "a list"
    ;   Kind = "a compound term"
    ).

                 /*******************************
                 *            ENCODE            *
                 *******************************/

%!  schema_encode(+Dict, -Bytes) is det.
%
%   Check Dict (schema_check/1) and serialise it as compact JSON: type and
%   seq first, then the fields in schema order.  Every non-ASCII character
%   is written as a \uXXXX escape, so Bytes is an ASCII string whose
%   characters are the bytes to send (send it as a frame directly).
%   Throws error(bridge_error("message of N bytes exceeds M", ''), _) if
%   the text is longer than max_message_bytes.

schema_encode(Dict, Bytes) :-
    (   encode_usual(Dict, Bytes0)
    ->  Bytes = Bytes0
    ;   encode_checked(Dict, Bytes)
    ).

%   encode_usual(+Dict, -Bytes) is semidet: the usual message (every
%   value already in the form the message carries: floats finite floats,
%   enums and the type atoms, strings strings, within the limits) encoded
%   with one dict unification for its keys and values; fails, having
%   changed nothing, for anything else, which encode_checked/2 then
%   converts or refuses with the error that names what is wrong.  The same
%   bytes as encode_checked/2 (the same pieces, the key texts joined).
encode_usual(Dict, Bytes) :-
    (   usual_compiled,
        zmq_json_usual(Dict, Bytes0)
    ->  Bytes = Bytes0
    ;   encode_usual_prolog(Dict, Bytes)
    ).

%   encode_usual_prolog(+Dict, -Bytes) is semidet: encode_usual/2 in
%   Prolog (the reference of zmq_json_usual/2, and what takes the usual
%   messages the C declines: a big integer, a user's float_format)
encode_usual_prolog(Dict, Bytes) :-
    is_dict(Dict),
    get_dict(type, Dict, Type),
    atom(Type),
    type_plan(Type, Template, Seq, Plan),
    Template = Dict,
    integer(Seq), Seq >= 0,
    usual_pieces(Plan, Pieces, ["}"]),
    atomics_to_string(["{\"type\":\"", Type, "\",\"seq\":", Seq|Pieces], Bytes),
    string_length(Bytes, Len),
    limit(max_message_bytes, Max),
    Len =< Max.

usual_pieces([], P, P).
usual_pieces([field(_, Spec, V, Prefix)|Fs], [Prefix|P0], P) :-
    usual_value(Spec, V, P0, P1),
    usual_pieces(Fs, P1, P).

%   usual_value(+Spec, +Value, -Pieces, ?Tail) is semidet: Value as it is
%   written (json_value/4) when it needs no conversion and is valid (the
%   tests of check_value/5 in encode mode).  A finite float is given as
%   its text, made in C (zmq_float_text/2: the text atomics_to_string/2
%   would make of it, the digits' conversion being most of a message's
%   encoding).
usual_value(float, X, [T|P], P) :-
    (   zmq_float_text(X, T0)
    ->  T = T0
    ;   finite_float(X),
        T = X
    ).
usual_value(int, X, [X|P], P) :-
    integer(X).
usual_value(bool, X, [X|P], P) :-
    ( X == true -> true ; X == false ).
usual_value(enum(Values), X, ["\"", X, "\""|P], P) :-
    atom(X),
    memberchk(X, Values).
usual_value(string, S, ["\"", E, "\""|P], P) :-
    usual_string(S),
    json_escape(S, E).
usual_value(float_list, L, ["["|P0], P) :-
    usual_float_list(L),
    list_items(L, P0, ["]"|P]).

finite_float(X) :-
    float(X),
    float_class(X, C),
    C \== nan, C \== infinite.

usual_string(S) :-
    string(S),
    string_length(S, Len),
    limit(max_string, Max),
    Len =< Max.

usual_float_list(L) :-
    is_list(L),
    length(L, N),
    limit(max_list, Max),
    N =< Max,
    maplist(finite_float, L).

%   encode_checked(+Dict, -Bytes): every check of schema_check/1, the
%   values converted (ints in float fields, atoms in string fields,
%   strings in enum fields), or the error that names what is wrong
encode_checked(Dict, Bytes) :-
    envelope(Dict, Fields, encode),
    get_dict(type, Dict, Type),
    get_dict(seq, Dict, Seq),
    foldl(encode_field(Dict), Fields, Pieces, ["}"]),
    atomics_to_string(["{\"type\":\"", Type, "\",\"seq\":", Seq|Pieces], Bytes),
    check_length(Bytes).

%   check_length(+Bytes): Bytes (sent or received) is no longer than
%   max_message_bytes; else bridge_error("message of N bytes exceeds M", '').

check_length(Bytes) :-
    string_length(Bytes, Len),
    limit(max_message_bytes, Max),
    (   Len =< Max
    ->  true
    ;   format(string(R), "message of ~d bytes exceeds ~d", [Len, Max]),
        bridge_error(R, '')
    ).

encode_field(Dict, Name-Spec, [",\"", Name, "\":"|P0], P) :-
    get_dict(Name, Dict, V),
    check_value(Spec, V, Name, encode, X),
    json_value(Spec, X, P0, P).

json_value(float, X, [X|P], P) :- !.
json_value(int, X, [X|P], P) :- !.
json_value(bool, X, [X|P], P) :- !.
json_value(enum(_), X, ["\"", X, "\""|P], P) :- !.      % enum values: plain names
json_value(string, S, ["\"", E, "\""|P], P) :- !,
    json_escape(S, E).
json_value(float_list, L, ["["|P0], P) :-
    list_items(L, P0, ["]"|P]).

list_items([], P, P).
list_items([X|T], [X|P0], P) :-
    list_items_rest(T, P0, P).

list_items_rest([], P, P).
list_items_rest([X|T], [",", X|P0], P) :-
    list_items_rest(T, P0, P).

%!  json_escape(+String, -Escaped) is det.
%
%   Escaped is String with `"`, `\`, control characters and every
%   character outside printable ASCII written as JSON escapes (characters
%   above U+FFFF as UTF-16 surrogate pairs).

json_escape(S, E) :-
    string_codes(S, Cs),
    (   plain_ascii(Cs)
    ->  E = S
    ;   phrase(escape_codes(Cs), Es),
        string_codes(E, Es)
    ).

plain_ascii([]).
plain_ascii([C|T]) :-
    C >= 0x20, C =< 0x7E, C =\= 0'", C =\= 0'\\,
    plain_ascii(T).

escape_codes([]) --> [].
escape_codes([C|T]) --> escape_code(C), escape_codes(T).

escape_code(0'") --> !, "\\\"".
escape_code(0'\\) --> !, "\\\\".
escape_code(0'\n) --> !, "\\n".
escape_code(0'\t) --> !, "\\t".
escape_code(0'\r) --> !, "\\r".
escape_code(C) --> { C >= 0x20, C =< 0x7E }, !, [C].
escape_code(C) --> { C > 0xFFFF }, !,
    { H is 0xD800 + ((C - 0x10000) >> 10),
      L is 0xDC00 + ((C - 0x10000) /\ 0x3FF) },
    hex4(H), hex4(L).
escape_code(C) --> hex4(C).

hex4(C) -->
    { format(codes(Hex), "\\u~|~`0t~16r~4+", [C]) },
    Hex.


                 /*******************************
                 *            DECODE            *
                 *******************************/

%!  schema_decode(+Bytes, -Dict) is det.
%
%   Parse Bytes (text whose characters are the received bytes, as an
%   `octet` frame gives them) as UTF-8 JSON and check it against the
%   schema.  Dict has type and enum values as atoms, strings as strings,
%   floats as floats (ints in float fields are converted), bools as
%   true/false.  Throws error(bridge_error(Reason, Field), _) for an
%   oversize message, bytes that are not UTF-8, text that is not one JSON
%   object, and every schema violation.

schema_decode(Bytes, Dict) :-
    (   string(Bytes) -> true ; must_be(text, Bytes) ),
    check_length(Bytes),
    (   usual_compiled,
        zmq_json_usual_decode(Bytes, Dict0)     % the usual message, in one call
    ->  Dict = Dict0
    ;   catch(zmq_json_parse(Bytes, Raw), error(syntax_error(json(Why)), _),
              not_json(Why)),
        (   decode_usual(Raw, Dict0)
        ->  Dict = Dict0
        ;   decode_checked(Raw, Dict)
        )
    ).

%   decode_usual(+Raw, -Dict) is semidet: the usual received message
%   (every key of its type, floats finite floats, within the limits)
%   checked with one dict unification for its keys and values, the type
%   and enum values made atoms; fails for anything else, which
%   decode_checked/2 then converts (ints in float fields) or refuses with
%   the error that names what is wrong.  The same dict as decode_checked/2.
decode_usual(Raw, Dict) :-
    is_dict(Raw),
    get_dict(type, Raw, TypeS),
    string(TypeS),
    atom_string(Type, TypeS),
    decode_plan(Type, Received, Seq, Dict0, Checks),
    Received = Raw,
    integer(Seq), Seq >= 0,
    usual_received(Checks),
    Dict = Dict0.

%   usual_received(+Checks): every received value needs no conversion but
%   the enum's (a string made an atom) and is valid (the tests of
%   check_value/5 in decode mode); each check's Out is the decoded value
usual_received([]).
usual_received([check(Spec, V, X)|Cs]) :-
    usual_received_value(Spec, V, X),
    usual_received(Cs).

usual_received_value(float, X, X) :- finite_float(X).
usual_received_value(int, X, X) :- integer(X).
usual_received_value(bool, X, X) :- ( X == true -> true ; X == false ).
usual_received_value(string, X, X) :- usual_string(X).
usual_received_value(enum(Values), S, A) :-
    string(S),
    atom_string(A, S),
    memberchk(A, Values).
usual_received_value(float_list, X, X) :- usual_float_list(X).

%   decode_checked(+Raw, -Dict): every check and conversion of a received
%   message, or the error that names what is wrong
decode_checked(Raw, Dict) :-
    envelope(Raw, Fields, decode),
    get_dict(type, Raw, TypeS),
    atom_string(Type, TypeS),
    get_dict(seq, Raw, Seq),
    foldl(decode_field(Raw), Fields, Pairs, []),
    dict_pairs(Dict, _, [type-Type, seq-Seq|Pairs]).

decode_field(Raw, Name-Spec, [Name-X|T], T) :-
    get_dict(Name, Raw, V),
    check_value(Spec, V, Name, decode, X).

not_json('not UTF-8') :-
    !,
    bridge_error("message is not UTF-8 text", '').
not_json('duplicate key in object') :-
    !,
    bridge_error("message is not JSON: duplicate key in object", '').
not_json(Why) :-
    format(string(R), "message is not JSON: ~w", [Why]),
    bridge_error(R, '').


                 /*******************************
                 *           MESSAGES           *
                 *******************************/

:- multifile prolog:error_message//1.

prolog:error_message(bridge_error(Reason, Field)) -->
    (   { Field == '' }
    ->  [ 'bridge message refused: ~w'-[Reason] ]
    ;   [ 'bridge message refused: ~w (field ~w)'-[Reason, Field] ]
    ).
