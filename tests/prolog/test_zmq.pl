/*  Tests of the foreign library bridge/c/zmq4pl.c through bridge/prolog/zmq.pl.
    Every peer here is a second libzmq socket in this process or the raw
    pyzmq peer; blocking goals run under within/2 so a bug cannot hang. */

:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(http/json)).
:- use_module('../../bridge/prolog/zmq').
:- use_module(bridge_test_support).

:- begin_tests(zmq).

all_bytes(S) :-
    numlist(0, 255, Cs),
    string_codes(S, Cs).

test(bind_wildcard_reads_back_endpoint) :-
    zmq_with_socket(router, S, [bind('tcp://127.0.0.1:*', Bound)],
                    zmq_getsockopt(S, last_endpoint(Last))),
    assertion(Bound == Last),
    split_string(Bound, ":", "", ["tcp", "//127.0.0.1", PortS]),
    number_string(Port, PortS),
    assertion((integer(Port), Port > 0, Port < 65536)).

test(bound_endpoint_is_connectable) :-
    zmq_with_socket(rep, Rep, [bind('tcp://127.0.0.1:*', Ep)],
      zmq_with_socket(req, Req, [connect(Ep)],
        within(5, ( zmq_send_multipart(Req, ["ping"]),
                    zmq_recv_multipart(Rep, Got, 2000),
                    zmq_send_multipart(Rep, ["pong"]),
                    zmq_recv_multipart(Req, Back, 2000) )))),
    assertion(Got == ["ping"]),
    assertion(Back == ["pong"]).

test(multipart_binary_round_trip) :-
    all_bytes(Bin),
    Frames = [Bin, "", "text", utf8("h\u00e9llo \u2713 \U0001F600")],
    zmq_with_socket(router, R, [bind('tcp://127.0.0.1:*', Ep)],
      zmq_with_socket(dealer, D, [routing_id("\u0000id\u00ff"), connect(Ep)],
        within(5, ( zmq_send_multipart(D, Frames),
                    zmq_recv_multipart(R, [Id|Got], 2000),
                    zmq_send_multipart(R, [Id|Got]),
                    zmq_recv_multipart(D, Back, 2000) )))),
    assertion(Id == "\u0000id\u00ff"),
    % the UTF-8 frame arrives as its bytes: e9 -> c3 a9, etc.
    assertion(Got = [Bin, "", "text", _]),
    Got = [_, _, _, U8],
    zmq_utf8_text(U8, Text),
    assertion(Text == "h\u00e9llo \u2713 \U0001F600"),
    string_length(U8, NBytes),
    assertion(NBytes =:= 1 + 2 + 3 + 1 + 3 + 1 + 4),   % h é llo ' ' ✓ ' ' 😀
    assertion(Back == Got).

test(receive_utf8_encoding) :-
    zmq_with_socket(pull, P, [bind('tcp://127.0.0.1:*', Ep)],
      zmq_with_socket(push, Q, [connect(Ep)],
        within(5, ( zmq_send_multipart(Q, [utf8("\u00e9\u2713")]),
                    zmq_recv_multipart(P, Got, 2000, utf8),
                    zmq_send_multipart(Q, ["\u00ff"]),
                    catch(zmq_recv_multipart(P, _, 2000, utf8), E, true) )))),
    assertion(Got == ["\u00e9\u2713"]),
    assertion(E = error(representation_error(utf8), _)).

test(utf8_text_strict) :-
    zmq_utf8_text("abc", A), assertion(A == "abc"),
    zmq_utf8_text("\u00c3\u00a9", B), assertion(B == "\u00e9"),
    forall(member(Bad, ["\u00ff", "\u00c3", "\u00c0\u00af",      % overlong '/'
                        "\u00ed\u00a0\u0080",                     % surrogate
                        "\u00f4\u0090\u0080\u0080"]),             % > U+10FFFF
           assertion(catch(zmq_utf8_text(Bad, _), error(representation_error(utf8), _), true))).

test(bad_frame_sends_nothing) :-
    zmq_with_socket(pull, P, [bind('tcp://127.0.0.1:*', Ep)],
      zmq_with_socket(push, Q, [connect(Ep)],
        within(5, ( catch(zmq_send_multipart(Q, ["ok", "\u2713"]), E, true),
                    zmq_send_multipart(Q, ["next"]),
                    zmq_recv_multipart(P, Got, 2000) )))),
    assertion(E = error(representation_error(_), _)),
    assertion(Got == ["next"]).

test(receive_timeout_fails, [fail]) :-
    zmq_with_socket(pull, P, [bind('tcp://127.0.0.1:*', _)],
                    within(5, zmq_recv_multipart(P, _, 50))).

test(receive_timeout_waits) :-
    get_time(T0),
    zmq_with_socket(pull, P, [bind('tcp://127.0.0.1:*', _)],
                    within(5, \+ zmq_recv_multipart(P, _, 120))),
    get_time(T1),
    assertion(T1 - T0 >= 0.115).

test(poll_readable) :-
    zmq_with_socket(pull, A, [bind('tcp://127.0.0.1:*', EA)],
      zmq_with_socket(pull, B, [bind('tcp://127.0.0.1:*', _)],
        zmq_with_socket(push, Q, [connect(EA)],
          within(5, ( zmq_poll_readable([A, B], 30, None),
                      zmq_send_multipart(Q, ["x"]),
                      zmq_poll_readable([A, B], 2000, Ready),
                      zmq_recv_multipart(A, _, 0) ))))),
    assertion(None == []),
    assertion(Ready == [A]).

test(pub_sub_subscribe) :-
    zmq_with_socket(pub, Pub, [bind('tcp://127.0.0.1:*', Ep)],
      zmq_with_socket(sub, Sub, [subscribe("keep"), connect(Ep)],
        within(10, ( repeat,
                     zmq_send_multipart(Pub, ["drop", "1"]),
                     zmq_send_multipart(Pub, ["keep", "2"]),
                     zmq_recv_multipart(Sub, Got, 50),
                     ! )))),
    assertion(Got == ["keep", "2"]).

test(closed_socket_existence_error) :-
    zmq_socket_new(pair, S),
    zmq_socket_close(S),
    zmq_socket_close(S),                        % twice is fine
    assertion(\+ zmq_socket_is_open(S)),
    catch(zmq_connect(S, 'tcp://127.0.0.1:1'), E, true),
    assertion(E = error(existence_error(zmq_socket, S), _)),
    catch(zmq_recv_multipart(S, _, 0), E2, true),
    assertion(E2 = error(existence_error(zmq_socket, S), _)),
    thread_create(( catch(zmq_connect(S, 'tcp://127.0.0.1:1'), E3, true),
                    thread_exit(E3) ), T, []),
    thread_join(T, exited(E3x)),
    assertion(E3x = error(existence_error(zmq_socket, S), _)).

test(other_thread_permission_error_open) :-
    zmq_socket_new(dealer, S),
    thread_create(( catch(zmq_send_multipart(S, ["x"], 0), E, true),
                    thread_exit(E) ), T, []),
    thread_join(T, exited(Ex)),
    zmq_socket_close(S),
    assertion(Ex = error(permission_error(use, zmq_socket, S), _)).

test(zmq_errors_are_named) :-
    zmq_socket_new(req, S),
    catch(zmq_connect(S, 'nosuch://x'), E1, true),
    catch(zmq_recv_multipart(S, _, 0), E2, true),        % REQ must send first
    catch(zmq_bind(S, 'tcp://127.0.0.1:notaport', _), E3, true),
    zmq_socket_close(S),
    assertion(E1 = error(zmq_error(eprotonosupport, _), _)),
    assertion(E2 = error(zmq_error(efsm, _), _)),
    assertion(E3 = error(zmq_error(einval, _), _)),
    E2 = error(zmq_error(_, Msg), _),
    assertion(string(Msg)).

test(address_in_use) :-
    zmq_with_socket(router, _, [bind('tcp://127.0.0.1:*', Ep)],
      zmq_with_socket(router, S2, [],
        catch(zmq_bind(S2, Ep, _), E, true))),
    assertion(E = error(zmq_error(eaddrinuse, _), _)).

test(bad_arguments) :-
    zmq_default_context(C),
    catch(zmq_socket_new(C, nosuchtype, _), E1, true),
    assertion(E1 = error(domain_error(zmq_socket_type, nosuchtype), _)),
    zmq_socket_new(pair, S),
    catch(zmq_setsockopt(S, nosuchoption(1)), E2, true),
    catch(zmq_recv_multipart(S, _, -5), E3, true),
    catch(zmq_recv_multipart(S, _, 0, latin9), E4, true),
    catch(zmq_send_multipart(S, [], 0), E5, true),
    catch(zmq_send_multipart(S, [f(x)], 0), E6, true),
    zmq_socket_close(S),
    catch(zmq_connect(not_a_socket, 'tcp://127.0.0.1:1'), E7, true),
    assertion(E2 = error(domain_error(zmq_option, nosuchoption(1)), _)),
    assertion(E3 = error(domain_error(zmq_timeout, -5), _)),
    assertion(E4 = error(domain_error(zmq_encoding, latin9), _)),
    assertion(E5 = error(domain_error(non_empty_list, []), _)),
    assertion(E6 = error(type_error(zmq_frame, f(x)), _)),
    assertion(E7 = error(type_error(zmq_socket, not_a_socket), _)).

test(socket_options_read_back) :-
    zmq_socket_new(dealer, S),
    zmq_setsockopt(S, linger(250)),
    zmq_setsockopt(S, sndhwm(17)),
    zmq_setsockopt(S, rcvhwm(19)),
    zmq_getsockopt(S, linger(L)),
    zmq_getsockopt(S, sndhwm(H1)),
    zmq_getsockopt(S, rcvhwm(H2)),
    zmq_socket_close(S),
    assertion(L-H1-H2 == 250-17-19).

test(default_linger_is_zero) :-
    zmq_context_new(C),
    zmq_socket_new(C, req, S),
    zmq_getsockopt(S, linger(L)),
    zmq_socket_close(S),
    zmq_context_close(C),
    assertion(L == 0).

test(context_close_refused_while_sockets_open) :-
    zmq_context_new(C),
    zmq_socket_new(C, req, S),
    zmq_connect(S, 'tcp://127.0.0.1:1'),
    zmq_send_multipart(S, ["unsent"]),          % queued, never delivered
    catch(zmq_context_close(C), E, true),
    assertion(E = error(permission_error(close, zmq_context, C), _)),
    zmq_socket_close(S),
    within(5, zmq_context_close(C)),            % linger 0: does not wait
    catch(zmq_socket_new(C, req, _), E2, true),
    assertion(E2 = error(existence_error(zmq_context, C), _)).

test(with_socket_closes_on_exception) :-
    catch(zmq_with_socket(pair, S, [], ( nb_setval(test_zmq_socket, S),
                                         throw(oops) )),
          oops, true),
    nb_getval(test_zmq_socket, S1),
    nb_delete(test_zmq_socket),
    assertion(\+ zmq_socket_is_open(S1)).

%   signal_ends_block(?S, :Setup, :Block): a thread runs Setup (which makes
%   the socket S), says it is about to block, and runs Block on S; a
%   thread_signal/2 throw(wake_up) ends Block, the thread closes S and
%   exits with wake_up.

signal_ends_block(S, Setup, Block) :-
    thread_self(Me),
    thread_create(( Setup,
                    thread_send_message(Me, blocking),
                    catch(Block, E, true),
                    zmq_socket_close(S),
                    thread_exit(E) ), T, []),
    thread_get_message(blocking),
    sleep(0.1),
    thread_signal(T, throw(wake_up)),
    within(5, thread_join(T, Status)),
    assertion(Status == exited(wake_up)).

test(thread_signal_interrupts_receive) :-
    signal_ends_block(S, ( zmq_socket_new(pull, S),
                           zmq_bind(S, 'tcp://127.0.0.1:*', _) ),
                      zmq_recv_multipart(S, _, infinite)).

test(thread_signal_interrupts_poll) :-
    signal_ends_block(S, ( zmq_socket_new(pull, S),
                           zmq_bind(S, 'tcp://127.0.0.1:*', _) ),
                      zmq_poll_readable([S], infinite, _)).

test(thread_signal_interrupts_blocked_send) :-
    % a PUSH socket with no peer blocks in send
    signal_ends_block(S, zmq_socket_new(push, S),
                      zmq_send_multipart(S, ["x"], infinite)).

make_garbage_socket(Ep) :-
    zmq_socket_new(req, S),
    zmq_connect(S, Ep),
    zmq_send_multipart(S, ["never answered"]).

test(gc_of_unclosed_sockets_does_not_block_or_leak) :-
    garbage_collect, garbage_collect_atoms,
    fd_count(Fd0),
    zmq_with_socket(router, _, [bind('tcp://127.0.0.1:*', Ep)],
      within(60, ( forall(between(1, 300, _), make_garbage_socket(Ep)),
                   garbage_collect, garbage_collect_atoms,
                   garbage_collect, garbage_collect_atoms ))),
    % each open socket holds at least one fd (its mailbox); 300 leaked
    % sockets would show as >= 300 extra descriptors, however long we wait
    fd_count_settled(Fd0, 30, 20, Fd1),
    assertion(Fd1 - Fd0 < 30).

test(gc_of_unclosed_context) :-
    fd_count(Fd0),
    within(30, ( forall(between(1, 50, _),
                        ( zmq_context_new(C), zmq_socket_new(C, pair, _) )),
                 garbage_collect, garbage_collect_atoms,
                 garbage_collect, garbage_collect_atoms )),
    sleep(0.5),
    garbage_collect_atoms,
    fd_count_settled(Fd0, 30, 20, Fd1),
    assertion(Fd1 - Fd0 < 30).

test(version) :-
    zmq_version(Ma, Mi, Pa),
    assertion(Ma >= 4),
    assertion((integer(Mi), integer(Pa))).

:- end_tests(zmq).

:- begin_tests(zmq_json).

json_ok(Text, Term) :-
    zmq_json_parse(Text, Term).

json_bad(Text, Reason) :-
    catch(( zmq_json_parse(Text, _), Reason = accepted ),
          error(syntax_error(json(Reason)), json_position(P)),
          assertion(integer(P))).

same_dict(D1, D2) :-
    dict_pairs(D1, _, P1),
    dict_pairs(D2, _, P2),
    P1 == P2.

test(values_hand_checked) :-
    json_ok("[1, -0, 2.5, -0.0, 1E5, 1e-2, 123456789012345678901234567890, true, false, null, \"s\", [], {}]", L),
    assertion(L = [1, 0, 2.5, -0.0, 100000.0, 0.01, 123456789012345678901234567890,
                   true, false, null, "s", [], _]),
    last(L, D), assertion(is_dict(D)), assertion(dict_pairs(D, _, [])),
    json_ok(" {\"X_com\" : 1.5 , \"n\":{\"k\":[1,{\"z\":null}]}}\r\n\t", O),
    assertion(O =@= _{'X_com': 1.5, n: _{k: [1, _{z: null}]}}).

test(strings_and_escapes) :-
    json_ok("\"a\\\"b\\\\c\\/d\\b\\f\\n\\r\\t\\u0000\\u00e9\\ud83d\\ude00\"", S),
    assertion(S == "a\"b\\c/d\b\f\n\r\t\u0000\u00e9\U0001F600"),
    % raw UTF-8 bytes: c3 a9 is e-acute, f0 9f 98 80 is U+1F600
    json_ok("\"\u00c3\u00a9\u00f0\u009f\u0098\u0080\"", U),
    assertion(U == "\u00e9\U0001F600").

test(strict_refusals) :-
    forall(member(Text-Why,
                  [ "{\"a\":NaN}"-'illegal json',
                    "{\"a\":Infinity}"-'illegal json',
                    "[-Infinity]"-'illegal number',
                    "[1e400]"-'number out of the float range',
                    "[-1e400]"-'number out of the float range',
                    "[01]"-'leading zero in number',
                    "[1.]"-'illegal number',
                    "[.5]"-'illegal json',
                    "[1e]"-'illegal number',
                    "{\"a\":1} x"-'text after the value',
                    "{\"a\":1,\"a\":2}"-'duplicate key in object',
                    "\"\u0001\""-'control character in string',
                    "\"\\x\""-'bad escape in string',
                    "\"\\ud83d\""-'lone UTF-16 surrogate',
                    "\"\\ude00\""-'lone UTF-16 surrogate',
                    "\"\\u12\""-'short \\u escape',
                    "\"\\u12x4\""-'bad \\u escape',
                    "\"abc"-'unterminated string',
                    "\"\u00ff\""-'not UTF-8',
                    ""-'unexpected end of text',
                    "[1,]"-'illegal json',
                    "[1 2]"-'expected , or ] in array',
                    "{\"a\" 1}"-'expected : in object',
                    "{a:1}"-'expected a string key in object',
                    "tru"-'illegal json'
                  ]),
           ( json_bad(Text, Got),
             assertion(Got-Text == Why-Text) )).

test(nesting_limit) :-
    length(O, 64), maplist(=(0'[), O), length(C, 64), maplist(=(0']), C),
    append(O, C, Cs), string_codes(Ok, Cs),
    json_ok(Ok, _),
    string_concat("[", Ok, Deep0), string_concat(Deep0, "]", Deep),
    json_bad(Deep, Why),
    assertion(Why == 'nesting too deep').

test(agrees_with_library_json) :-
    % library(http/json) as the independent reader on valid inputs
    Texts = [ "{\"type\":\"sonar\",\"seq\":1,\"ping_t\":[0.1,0.25,1e-3],\"x\":[[],{}]}",
              "[1,2,3,-4.5e10,\"\\u00e9\",true,null]",
              "{\"a\":{\"b\":{\"c\":\"deep\"}},\"n\":-0.000125}" ],
    forall(member(T, Texts),
           ( zmq_json_parse(T, Mine),
             zmq_utf8_text(T, U),
             atom_json_dict(U, Lib, [value_string_as(string)]),
             assertion(Mine =@= Lib) )).

:- end_tests(zmq_json).
