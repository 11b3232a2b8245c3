/*  The executive's transport: the loop that sends directives to the
    tactical level, receives its events, steps the pure phase machine
    (executive.pl) and writes events.jsonl.  This is the only part of the
    strategic level that touches sockets and files.
*/

:- module(driver,
          [ run_mission/5,              % +Mission, +Endpoint, +RunDir, +Options, -Outcome
            driver_parameter/2,         % ?Name, ?Value
            write_log_line/2            % +Stream, +Dict
          ]).
:- use_module(library(error)).
:- use_module(library(option)).
:- use_module(library(apply)).
:- use_module(library(filesex)).
:- use_module(library(http/json)).
:- use_module(search_paths).
:- use_module(error_text).
:- use_module(executive).
:- use_module(phoenix(bridge/prolog/bridge_client)).
:- use_module(phoenix(bridge/prolog/zmq), [zmq_float_text/2]).

/** <module> Mission driver (transport and logging)

The loop: send `directive` idle; then receive the next `event` (the reply
to the directive), step the executive, append its log records to
RunDir/events.jsonl (one JSON object a line, flushed per line), send the
next directive; until the `ended` event.  The tactical level answers a
directive at least every 0.5 s of wall time (a heartbeat event when
nothing happened), so a reply that does not come within
driver_parameter(event_timeout_s) means the tactical level is dead.
*/

%!  driver_parameter(?Name, ?Value) is nondet.
%
%     - event_timeout_s (5.0): wall seconds to wait for the reply to a
%       directive before declaring the tactical level dead (it sends a
%       heartbeat at least every 0.5 s).  No retries: a directive is
%       never sent twice.

driver_parameter(event_timeout_s, 5.0).

%!  run_mission(+Mission, +Endpoint, +RunDir, +Options, -Outcome) is det.
%
%   Run the validated Mission against the tactical level at Endpoint,
%   logging to RunDir/events.jsonl (created, appended to).  Outcome is
%   `success`, failure(Cause) or transport_error(Message) (Cause, Message
%   strings).  A transport error is logged as a `fault` record and a
%   mission_end record before returning.  Options:
%
%     - timeout(Seconds): overrides event_timeout_s.
%     - observer(:Goal): call(Goal, State) after every step (the console
%       keeps its view of the mission this way).
%     - stop_requested(:Goal): call(Goal) is tried after every event;
%       when it succeeds while the mission runs the executive is stopped
%       (executive:executive_stop/5, outcome abort).

:- meta_predicate run_mission(+, +, +, :, -).

run_mission(Mission, Endpoint, RunDir, Module:Options, Outcome) :-
    must_be(dict, Mission),
    must_be(atomic, Endpoint),
    must_be(atomic, RunDir),
    must_be(list, Options),
    driver_parameter(event_timeout_s, T0),
    option(timeout(Timeout), Options, T0),
    (   number(Timeout), Timeout > 0 -> true ; type_error(positive_number, Timeout) ),
    (   option(observer(Obs0), Options) -> Obs = Module:Obs0 ; Obs = none ),
    (   option(stop_requested(St0), Options) -> Stop = Module:St0 ; Stop = fail ),
    make_directory_path(RunDir),
    directory_file_path(RunDir, 'events.jsonl', LogFile),
    executive_init(Mission, S0),
    setup_call_cleanup(
        open(LogFile, append, Log, [encoding(utf8)]),
        guarded_run(Mission, Endpoint, Timeout, Log, Obs, Stop, S0, Outcome),
        close(Log)).

guarded_run(Mission, Endpoint, Timeout, Log, Obs, Stop, S0, Outcome) :-
    note_last_state(S0),
    catch(setup_call_cleanup(
              bridge_open(Endpoint, C, [timeout(Timeout), retries(0)]),
              ( executive_initial_directive(S0, D0),
                loop(C, Log, Obs, Stop, S0, D0, S),
                executive_outcome(S, Outcome)
              ),
              bridge_close(C)),
          E,
          transport_failure(E, Mission, Endpoint, Log, Outcome)).

transport_failure(E, _Mission, Endpoint, Log, transport_error(Msg)) :-
    transport_error(E), !,
    error_text(E, Msg0),
    format(string(Msg), "transport (~w): ~s", [Endpoint, Msg0]),
    nb_getval(driver_last_state, last(T, Phase0)),
    (   Phase0 == none -> Phase = "" ; atom_string(Phase0, Phase) ),
    write_log_line(Log, _{event: fault, t: T, phase: Phase, detail: Msg}),
    write_log_line(Log, _{event: mission_end, t: T, outcome: failure, cause: Msg}).
transport_failure(E, _, _, _, _) :-
    throw(E).

% note_last_state(+State): keep what a transport failure's records need of
% the executive's latest state (its clock and phase), not the whole state:
% nb_setval/2 copies its value, and the state holds the whole mission.
note_last_state(S) :-
    nb_setval(driver_last_state, last(S.t, S.phase)).

transport_error(error(bridge_timeout(_, _), _)).
transport_error(error(bridge_refused(_, _), _)).
transport_error(error(bridge_error(_, _), _)).

loop(C, Log, Obs, Stop, S0, D0, S) :-
    bridge_request(C, D0, Ev),
    executive_step(S0, Ev, S1, D1, Logs1),
    (   executive_running(S1), call(Stop)
    ->  executive_stop(S1, S1.t, S2, D2, Logs2)
    ;   S2 = S1, D2 = D1, Logs2 = []
    ),
    note_last_state(S2),
    maplist(write_log_line(Log), Logs1),
    maplist(write_log_line(Log), Logs2),
    (   Obs == none -> true ; ignore(call(Obs, S2)) ),
    (   executive_finished(S2)
    ->  S = S2
    ;   loop(C, Log, Obs, Stop, S2, D2, S)
    ).

%!  write_log_line(+Stream, +Dict) is det.
%
%   Write Dict as one line of JSON on Stream and flush it: the text of
%   json_write_dict(Stream, Dict, [width(0)]).  A record of numbers,
%   atoms, strings and dicts of these, on a UTF-8 stream at the start of a
%   line, is built as one string and written at once (log_line_text/2:
%   json_write_dict/3 writes each piece with its own call); any other goes
%   through json_write_dict/3 itself.

write_log_line(Stream, Dict) :-
    (   fast_log_stream(Stream),
        log_line_text(Dict, Text)
    ->  write(Stream, Text)
    ;   json_write_dict(Stream, Dict, [width(0)])
    ),
    nl(Stream),
    flush_output(Stream).

% A UTF-8 stream (every character is written as it is, so a text's JSON
% does not depend on the stream) at the start of a line: json_write_dict/3
% writes a space before an object that does not start its line
% (library(http/json), space_if_not_at_left_margin/2).  Not when
% library(http/json)'s hooks are defined, which could change the text.
fast_log_stream(Stream) :-
    stream_pair(Stream, _, Out),
    line_position(Out, 0),
    stream_property(Out, encoding(utf8)),
    \+ json_hooks_defined.

json_hooks_defined :-
    (   predicate_property(json:json_write_hook(_, _, _, _), number_of_clauses(N)), N > 0
    ->  true
    ;   predicate_property(json:json_dict_pairs(_, _), number_of_clauses(N)), N > 0
    ).

%   log_line_text(+Dict, -Text) is semidet: Text is what json_write_dict/3
%   with width(0) writes for Dict at the start of a line on a UTF-8
%   stream: the keys in standard order, ", " between pairs, a space before
%   a nested object, numbers as write/2 writes them, the atoms true, false
%   and null as they are, other text as json_write_string/2 writes it.
%   (A float's text, write/2's, is made in C: zmq_float_text/2.)
%   Fails for anything else (a list, a compound, a rational, a non-finite
%   float), which json_write_dict/3 then writes or refuses itself.
log_line_text(Dict, Text) :-
    is_dict(Dict),
    object_pieces(Dict, Pieces, []),
    atomics_to_string(Pieces, Text).

object_pieces(Dict, ["{"|P0], P) :-
    dict_pairs(Dict, _, Pairs),
    pair_pieces(Pairs, P0, ["}"|P]).

pair_pieces([], P, P).
pair_pieces([K-V|KVs], [KT, ":"|P0], P) :-
    atom_json_text(K, KT),
    value_pieces(V, P0, P1),
    (   KVs == []
    ->  P1 = P
    ;   P1 = [", "|P2],
        pair_pieces(KVs, P2, P)
    ).

value_pieces(V, [T|P], P) :-
    (   integer(V)
    ->  T = V
    ;   float(V)
    ->  zmq_float_text(V, T)            % write/2's text of a finite float, in C
    ), !.
value_pieces(V, [T|P], P) :-
    atom(V), !,
    (   memberchk(V, [true, false, null])
    ->  T = V
    ;   atom_json_text(V, T)
    ).
value_pieces(V, [T|P], P) :-
    string(V), !,
    json_text(V, T).
value_pieces(V, [" "|P0], P) :-
    is_dict(V),
    object_pieces(V, P0, P).

%   atom_json_text(+Atom, -Text): the JSON string of Atom (a key, a phase
%   or outcome name), kept once made: a run logs few distinct atoms, the
%   same ones line after line.
:- dynamic json_atom_text/2.

atom_json_text(A, T) :-
    (   json_atom_text(A, T0)
    ->  T = T0
    ;   json_text(A, T),
        assertz(json_atom_text(A, T))
    ).

%   json_text(+Text, -JSON) is semidet: fails for a text that a string
%   stream cannot hold (a lone surrogate), which json_write_dict/3 then
%   writes or refuses itself.
json_text(Text, JSON) :-
    catch(with_output_to(string(JSON), json:json_write_string(current_output, Text)),
          error(_, _), fail).
