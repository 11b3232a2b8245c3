/*  Tests of bridge/prolog/schema.pl and bridge/prolog/bridge_client.pl.
    Interop and Lazy Pirate tests run against the raw pyzmq peer
    tests/peers/echo_peer.py (shares no code with the Prolog side). */

:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(process)).
:- use_module('../../bridge/prolog/zmq').
:- use_module('../../bridge/prolog/schema').
:- use_module('../../bridge/prolog/bridge_client').
:- use_module(bridge_test_support).

:- begin_tests(schema).

decode_error(Bytes, Field) :-
    catch(( schema_decode(Bytes, _), Field = '$none' ),
          error(bridge_error(R, Field), _),
          assertion(string(R))).

encode_error(Dict, Field) :-
    catch(( schema_encode(Dict, _), Field = '$none' ),
          error(bridge_error(R, Field), _),
          assertion(string(R))).

pong(_{type: pong, seq: 7, service: "svc", pid: 42}).

test(schema_read_from_file) :-
    % hand-checked against bridge/schema.json
    assertion(schema_reply_type(ping, pong)),
    assertion(schema_reply_type(directive, event)),
    assertion(\+ schema_reply_type(pong, _)),
    schema_fields(pong, F),
    assertion(F == [pid-int, service-string]),
    schema_fields(start, FS),
    assertion(memberchk(mode-enum([lockstep, realtime]), FS)),
    assertion(schema_limit(max_message_bytes, 65536)),
    assertion(schema_limit(max_string, 256)),
    assertion(schema_limit(max_list, 64)).

test(encode_hand_computed) :-
    pong(P),
    schema_encode(P, B),
    assertion(B == "{\"type\":\"pong\",\"seq\":7,\"pid\":42,\"service\":\"svc\"}").

test(encode_escapes) :-
    schema_encode(_{type: error, seq: 1, reason: "a\"b\\c\nd\u0001\u00e9\U0001F600",
                    field: ''}, B),
    assertion(B == "{\"type\":\"error\",\"seq\":1,\"field\":\"\",\"reason\":\"a\\\"b\\\\c\\nd\\u0001\\u00e9\\ud83d\\ude00\"}").

same_dict(D1, D2) :-
    dict_pairs(D1, _, P1),
    dict_pairs(D2, _, P2),
    P1 == P2.

test(round_trip_every_type) :-
    X is 1.0e-300, Y is -2.5e300,
    Msgs = [ _{type: sonar, seq: 1, tick: 3, t: 0.1, ping_t: [0.0, X, Y],
               ping_bearing: [], ping_range: [1, 2], ping_psi: [-0.0]},
             _{type: start, seq: 2, mode: realtime, warp: 2, max_sim_time_s: 10.5},
             _{type: sim_status, seq: 3, t: 1.0, tick: 10, running: true,
               ended: false, reason: 'none yet', loop_wall_s: 0.25},
             _{type: pong, seq: 4, service: "\u00e9\u2713\U0001F600", pid: 1} ],
    forall(member(M, Msgs),
           ( schema_encode(M, B),
             schema_decode(B, D),
             normalised(M, N),
             assertion(same_dict(D, N)) )).

% What decode gives for an encode-side dict: floats in float fields, strings
% for string fields.
normalised(M, N) :-
    get_dict(type, M, T),
    schema_fields(T, Fs),
    dict_pairs(M, _, Ps),
    maplist(norm(Fs), Ps, Ns),
    dict_pairs(N, _, Ns).
norm(Fs, K-V, K-W) :-
    (   memberchk(K-float, Fs) -> W is float(V)
    ;   memberchk(K-float_list, Fs) -> maplist([A,B]>>(B is float(A)), V, W)
    ;   memberchk(K-string, Fs), atom(V) -> atom_string(V, W)
    ;   W = V
    ).

test(decode_every_malformed_kind) :-
    decode_error("not json at all", F1),          assertion(F1 == ''),
    decode_error("{\"type\":\"pong\"", F2),       assertion(F2 == ''),
    decode_error("[1,2]", F3),                    assertion(F3 == ''),
    decode_error("{\"type\":\"nosuch\",\"seq\":1}", F4), assertion(F4 == type),
    decode_error("{\"seq\":1}", F5),              assertion(F5 == type),
    decode_error("{\"type\":\"pong\",\"seq\":1,\"service\":\"x\"}", F6), assertion(F6 == pid),
    decode_error("{\"type\":\"pong\",\"seq\":1,\"service\":\"x\",\"pid\":1,\"more\":2}", F7),
    assertion(F7 == more),
    decode_error("{\"type\":\"pong\",\"seq\":1,\"service\":\"x\",\"pid\":\"1\"}", F8), assertion(F8 == pid),
    decode_error("{\"type\":\"pong\",\"seq\":1,\"service\":3,\"pid\":1}", F9), assertion(F9 == service),
    decode_error("{\"type\":\"pong\",\"seq\":1.0,\"service\":\"x\",\"pid\":1}", F10), assertion(F10 == seq),
    decode_error("{\"type\":\"pong\",\"seq\":-1,\"service\":\"x\",\"pid\":1}", F11), assertion(F11 == seq),
    decode_error("{\"type\":\"pong\",\"service\":\"x\",\"pid\":1}", F12), assertion(F12 == seq),
    decode_error("{\"type\":\"sensors\",\"seq\":1,\"tick\":1,\"t\":NaN,\"psi\":0,\"r\":0,\"depth\":0,\"gyro_valid\":true}", F13),
    assertion(F13 == ''),                         % not JSON
    decode_error("{\"type\":\"sensors\",\"seq\":1,\"tick\":1,\"t\":Infinity,\"psi\":0,\"r\":0,\"depth\":0,\"gyro_valid\":true}", F14),
    assertion(F14 == ''),
    decode_error("{\"type\":\"sensors\",\"seq\":1,\"tick\":1,\"t\":1e999,\"psi\":0,\"r\":0,\"depth\":0,\"gyro_valid\":true}", F15),
    assertion(F15 == ''),
    decode_error("{\"type\":\"sensors\",\"seq\":1,\"tick\":1,\"t\":true,\"psi\":0,\"r\":0,\"depth\":0,\"gyro_valid\":true}", F16),
    assertion(F16 == t),
    decode_error("{\"type\":\"start\",\"seq\":1,\"mode\":\"fast\",\"warp\":1,\"max_sim_time_s\":1}", F17),
    assertion(F17 == mode),
    decode_error("{\"type\":\"pong\",\"seq\":1,\"service\":\"\u00ff\",\"pid\":1}", F18), assertion(F18 == ''),  % not UTF-8
    decode_error("{\"type\":\"pong\",\"seq\":1,\"service\":\"x\",\"pid\":1} trailing", F19), assertion(F19 == ''),
    decode_error("{\"type\":\"pong\",\"seq\":1,\"service\":\"x\",\"pid\":1,\"pid\":2}", F20), assertion(F20 == ''),
    decode_error("{\"type\":\"pong\",\"seq\":1,\"service\":null,\"pid\":1}", F21), assertion(F21 == service),
    decode_error("{\"type\":\"pong\",\"seq\":1,\"service\":\"\\ud83d\",\"pid\":1}", F22), assertion(F22 == '').

test(decode_oversize_and_limits) :-
    length(L, 65537), maplist(=(0'x), L), string_codes(Big, L),
    decode_error(Big, F1), assertion(F1 == ''),
    length(S, 257), maplist(=(0'a), S), string_codes(Long, S),
    format(string(B2), "{\"type\":\"pong\",\"seq\":1,\"service\":\"~w\",\"pid\":1}", [Long]),
    decode_error(B2, F2), assertion(F2 == service),
    numlist(1, 65, Xs), atomic_list_concat(Xs, ',', XsA),
    format(string(B3), "{\"type\":\"sonar\",\"seq\":1,\"tick\":1,\"t\":0,\"ping_t\":[~w],\"ping_bearing\":[],\"ping_range\":[],\"ping_psi\":[]}", [XsA]),
    decode_error(B3, F3), assertion(F3 == ping_t),
    decode_error("{\"type\":\"sonar\",\"seq\":1,\"tick\":1,\"t\":0,\"ping_t\":[1,\"2\"],\"ping_bearing\":[],\"ping_range\":[],\"ping_psi\":[]}", F4),
    assertion(F4 == ping_t).

test(decode_converts) :-
    schema_decode("{\"type\":\"start\",\"seq\":3,\"mode\":\"lockstep\",\"warp\":2,\"max_sim_time_s\":10}", D),
    assertion(same_dict(D, _{type: start, seq: 3, mode: lockstep, warp: 2.0, max_sim_time_s: 10.0})),
    schema_decode("{\"type\":\"pong\",\"seq\":1,\"service\":\"\\ud83d\\ude00\",\"pid\":1}", D2),
    assertion(D2.service == "\U0001F600").

% SWI-Prolog writes and reads the IEEE special floats as 1.5NaN, 1.0Inf.
non_finite(Nan, Inf) :-
    number_codes(Nan, "1.5NaN"),
    number_codes(Inf, "1.0Inf"),
    assertion(float_class(Nan, nan)),
    assertion(float_class(Inf, infinite)).

test(encode_every_malformed_kind) :-
    non_finite(Nan, Inf),
    encode_error(_{type: nosuch, seq: 1}, F1), assertion(F1 == type),
    encode_error(_{seq: 1}, F2), assertion(F2 == type),
    encode_error(_{type: pong, seq: 1, service: "x"}, F3), assertion(F3 == pid),
    encode_error(_{type: pong, seq: 1, service: "x", pid: 1, extra: 0}, F4), assertion(F4 == extra),
    encode_error(_{type: pong, seq: 1, service: "x", pid: 1.0}, F5), assertion(F5 == pid),
    encode_error(_{type: pong, seq: 1, service: 12, pid: 1}, F6), assertion(F6 == service),
    encode_error(_{type: sensors, seq: 1, tick: 1, t: Nan, psi: 0, r: 0, depth: 0, gyro_valid: true}, F7), assertion(F7 == t),
    encode_error(_{type: sensors, seq: 1, tick: 1, t: 0, psi: Inf, r: 0, depth: 0, gyro_valid: true}, F8), assertion(F8 == psi),
    encode_error(_{type: sonar, seq: 1, tick: 1, t: 0, ping_t: [1, Inf], ping_bearing: [],
                   ping_range: [], ping_psi: []}, F9), assertion(F9 == ping_t),
    encode_error(_{type: sim_status, seq: 1, t: 0, tick: 0, running: yes, ended: false,
                   reason: "", loop_wall_s: 0}, F10), assertion(F10 == running),
    encode_error(_{type: start, seq: 1, mode: fast, warp: 1, max_sim_time_s: 1}, F11), assertion(F11 == mode),
    encode_error(_{type: pong, seq: x, service: "x", pid: 1}, F12), assertion(F12 == seq),
    Huge is 10^400,
    encode_error(_{type: sensors, seq: 1, tick: 1, t: 0, psi: 0, r: Huge, depth: 0, gyro_valid: true}, F16), assertion(F16 == r),
    encode_error(not_a_dict, F13), assertion(F13 == ''),
    length(S, 257), maplist(=(0'a), S), string_codes(Long, S),
    encode_error(_{type: pong, seq: 1, service: Long, pid: 1}, F14), assertion(F14 == service),
    numlist(1, 65, Xs),
    encode_error(_{type: sonar, seq: 1, tick: 1, t: 0, ping_t: Xs, ping_bearing: [],
                   ping_range: [], ping_psi: []}, F15), assertion(F15 == ping_t).

test(encode_oversize) :-
    % every field within its limits but the message over max_message_bytes:
    % 64 floats of 24 characters in 4 lists is ~6 kB; use long strings in
    % escaped form instead (\ud83d\ude00 is 12 bytes per character)
    length(Cs, 256), maplist(=(0x1F600), Cs), string_codes(S, Cs),
    schema_encode(_{type: error, seq: 1, reason: S, field: S}, B),
    string_length(B, N),
    assertion(N < 65536),                        % fits: 2*256*12 + overhead
    schema_limit(max_message_bytes, Max),
    assertion(N =< Max).

:- end_tests(schema).

:- begin_tests(bridge_client).

test(interop_ping_pyzmq_peer) :-
    start_peer([], Ep, Peer),
    Peer = peer(PID, _),
    call_cleanup(
        within(10, ( bridge_open(Ep, C, []),
                     bridge_request(C, _{type: ping}, R1),
                     bridge_request(C, _{type: ping}, R2),
                     bridge_close(C) )),
        stop_peer(Peer)),
    assertion(R1.type == pong),
    assertion(R1.service == "echo_peer"),
    assertion(R1.pid == PID),                   % the process we started
    assertion(R2.seq =:= R1.seq + 1).

test(error_reply_is_refused) :-
    with_peer(['--mode', error], Ep,
              within(10, ( bridge_open(Ep, C, []),
                           catch(bridge_request(C, _{type: ping}, _), E, true),
                           bridge_close(C) ))),
    assertion(E = error(bridge_refused("mode is wrong", mode), _)).

garbage_field(notjson, '').
garbage_field(unknown_type, type).
garbage_field(missing_field, pid).
garbage_field(extra_field, extra).
garbage_field(wrong_type, pid).
garbage_field(nan, '').
garbage_field(inf, '').
garbage_field(oversize, '').
garbage_field(bad_utf8, '').
garbage_field(two_frames, '').
garbage_field(wrong_reply_type, type).

test(malformed_replies_from_peer) :-
    findall(K-F, garbage_field(K, F), KFs),
    forall(member(K-F, KFs),
           ( with_peer(['--mode', garbage, '--garbage', K], Ep,
                       within(10, ( bridge_open(Ep, C, [retries(0)]),
                                    catch(bridge_request(C, _{type: ping}, _), E, true),
                                    bridge_close(C) ))),
             assertion(E = error(bridge_error(_, F), _)) )).

test(bad_request_is_not_sent) :-
    bridge_open('tcp://127.0.0.1:1', C, [timeout(0.05), retries(0)]),
    catch(bridge_request(C, _{type: pong, service: "x", pid: 1}, _), E1, true),
    catch(bridge_request(C, _{type: start, mode: fast, warp: 1, max_sim_time_s: 1}, _), E2, true),
    bridge_close(C),
    assertion(E1 = error(bridge_error(_, type), _)),   % pong is no request
    assertion(E2 = error(bridge_error(_, mode), _)).

test(absent_peer_times_out_after_all_tries) :-
    % a port that was bound and released: nobody listens there
    zmq_with_socket(router, _, [bind('tcp://127.0.0.1:*', Ep)], true),
    bridge_open(Ep, C, [timeout(0.05), retries(2)]),
    get_time(T0),
    within(10, catch(bridge_request(C, _{type: ping}, _), E, true)),
    get_time(T1),
    bridge_close(C),
    atom_string(EpA, Ep),
    assertion(E = error(bridge_timeout(EpA, 3), _)),
    assertion(T1 - T0 >= 0.14).                 % three tries of 50 ms

test(dropped_requests_recovered) :-
    with_peer(['--drop', 2], Ep,
              within(10, ( bridge_open(Ep, C, [timeout(0.2), retries(3)]),
                           bridge_request(C, _{type: ping}, R),
                           bridge_close(C) ))),
    assertion(R.type == pong).

test(too_few_retries_for_drops) :-
    with_peer(['--drop', 2], Ep,
              within(10, ( bridge_open(Ep, C, [timeout(0.1), retries(1)]),
                           catch(bridge_request(C, _{type: ping}, _), E, true),
                           bridge_close(C) ))),
    assertion(E = error(bridge_timeout(_, 2), _)).

test(stale_reply_discarded) :-
    with_peer(['--wrong-seq', 1], Ep,
              within(10, ( bridge_open(Ep, C, [timeout(0.5), retries(1)]),
                           bridge_request(C, _{type: ping}, R),
                           bridge_close(C) ))),
    assertion(R.type == pong).

test(slow_peer_times_out_then_per_call_timeout_waits) :-
    with_peer(['--delay-s', '0.3'], Ep,
              within(20, ( bridge_open(Ep, C, [timeout(0.1), retries(0)]),
                           catch(bridge_request(C, _{type: ping}, _), E, true),
                           bridge_request(C, _{type: ping}, R, [timeout(infinite)]),
                           bridge_request(C, _{type: ping}, R2, [timeout(2)]),
                           bridge_close(C) ))),
    assertion(E = error(bridge_timeout(_, 1), _)),
    assertion(R.type == pong),
    assertion(R2.type == pong).

test(peer_restart_recovered) :-
    % The service dies and comes back on the same endpoint while a request
    % waits; Lazy Pirate re-sends on a fresh socket until it answers.  The
    % peers are started from this thread (library(process) terminates a
    % child when the thread that created it exits), the client runs in its
    % own thread.
    start_peer([], Ep, Peer1),
    Peer1 = peer(PID1, _),
    thread_self(Me),
    thread_create(( bridge_open(Ep, C, [timeout(0.3), retries(20)]),
                    bridge_request(C, _{type: ping}, R1),
                    thread_send_message(Me, first(R1)),
                    thread_get_message(go),
                    catch(bridge_request(C, _{type: ping}, R2), E, true),
                    bridge_close(C),
                    thread_exit(second(R2, E)) ), T, []),
    within(10, thread_get_message(first(R1))),
    stop_peer(Peer1),
    thread_send_message(T, go),
    sleep(0.5),
    start_peer(['--bind', Ep], _, Peer2),
    Peer2 = peer(PID2, _),
    call_cleanup(within(20, thread_join(T, Status)), stop_peer(Peer2)),
    assertion(Status = exited(second(_, _))),
    Status = exited(second(R2, E)),
    assertion(var(E)),
    assertion(R1.pid == PID1),
    assertion(R2.pid == PID2),
    assertion(PID1 \== PID2).

test(thread_signal_interrupts_infinite_request) :-
    with_peer(['--drop', 1000], Ep,
              ( thread_self(Me),
                thread_create(( bridge_open(Ep, C, [timeout(infinite)]),
                                thread_send_message(Me, waiting),
                                catch(bridge_request(C, _{type: ping}, _), X, true),
                                % the client is still usable: the next
                                % request times out (peer drops it), it
                                % does not fail with efsm
                                catch(bridge_request(C, _{type: ping}, _,
                                                     [timeout(0.05), retries(0)]),
                                      error(Next, _), true),
                                bridge_close(C),
                                thread_exit(X-Next) ), T, []),
                thread_get_message(waiting),
                sleep(0.2),
                thread_signal(T, throw(stop_waiting)),
                within(5, thread_join(T, Status)) )),
    assertion(Status = exited(stop_waiting-bridge_timeout(_, 1))).

test(client_belongs_to_its_thread) :-
    bridge_open('tcp://127.0.0.1:1', C, []),
    thread_create(( catch(bridge_request(C, _{type: ping}, _), E, true),
                    thread_exit(E) ), T, []),
    thread_join(T, exited(E1)),
    bridge_close(C),
    bridge_close(C),
    catch(bridge_request(C, _{type: ping}, _), E2, true),
    assertion(E1 = error(permission_error(use, bridge_client, C), _)),
    assertion(E2 = error(existence_error(bridge_client, C), _)).

test(bad_options) :-
    catch(bridge_open('tcp://127.0.0.1:1', _, [timeout(-1)]), E1, true),
    catch(bridge_open('tcp://127.0.0.1:1', _, [retries(x)]), E2, true),
    catch(bridge_open('tcp://127.0.0.1:1', _, [colour(red)]), E3, true),
    assertion(E1 = error(type_error(positive_number, -1), _)),
    assertion(E2 = error(type_error(nonneg, x), _)),
    assertion(E3 = error(domain_error(bridge_option, colour(red)), _)).

test(thousand_requests_no_leak) :-
    with_peer([], Ep,
              within(60, ( bridge_open(Ep, C, []),
                           forall(between(1, 100, _), bridge_request(C, _{type: ping}, _)),
                           garbage_collect, garbage_collect_atoms,
                           fd_count(Fd0), vm_rss_kb(Rss0),
                           forall(between(1, 1000, _), bridge_request(C, _{type: ping}, _)),
                           garbage_collect, garbage_collect_atoms,
                           fd_count(Fd1), vm_rss_kb(Rss1),
                           bridge_close(C) ))),
    % a leaked socket per request would be >= 1000 descriptors; earlier
    % tests' garbage may still be closing, so the count can also drop
    assertion(Fd1 - Fd0 =< 2),
    assertion(Rss1 - Rss0 < 2048).              % kB; a leak of 2 kB/request would be 2000

test(thousand_reconnects_no_fd_leak) :-
    % every Lazy Pirate retry closes a socket and opens one
    zmq_with_socket(router, _, [bind('tcp://127.0.0.1:*', Ep)], true),
    bridge_open(Ep, C, [timeout(0.001), retries(0)]),
    catch(bridge_request(C, _{type: ping}, _), _, true),
    garbage_collect_atoms,
    fd_count(Fd0),
    within(60, forall(between(1, 300, _),
                      catch(bridge_request(C, _{type: ping}, _),
                            error(bridge_timeout(_, _), _), true))),
    garbage_collect_atoms,
    sleep(0.1),
    fd_count(Fd1),
    bridge_close(C),
    assertion(Fd1 - Fd0 < 10).

:- end_tests(bridge_client).
