/*  Round-trip benchmark of the Prolog side of the bridge.

    swipl bridge/prolog/bench_rtt.pl ENDPOINT N

    Sends N `ping` requests through bridge_request/3 (after a warm-up of
    `warmup` requests) to the service at ENDPOINT and prints one JSON line
    {"n": N, "median_us": M, "p99_us": P, "mean_us": A} (round trip
    Prolog -> service -> Prolog, microseconds of wall-clock time).
*/

:- use_module(library(lists)).
:- use_module(library(http/json)).
:- prolog_load_context(directory, Dir),
   asserta(user:file_search_path(bridge_prolog, Dir)).
:- use_module(bridge_prolog(bridge_client)).

:- initialization(main, main).

%!  bench_param(?Name, ?Value) is nondet.
%
%   warmup: requests sent before measuring (count).

bench_param(warmup, 200).

main :-
    current_prolog_flag(argv, Argv),
    (   Argv = [Endpoint, NA], atom_number(NA, N), integer(N), N > 0
    ->  true
    ;   format(user_error, "usage: swipl bench_rtt.pl ENDPOINT N~n", []),
        halt(2)
    ),
    bench_param(warmup, W),
    bridge_open(Endpoint, C, [timeout(5), retries(0)]),
    forall(between(1, W, _), bridge_request(C, _{type: ping}, _)),
    numlist(1, N, Is),
    maplist(time_one(C), Is, Ts),
    bridge_close(C),
    msort(Ts, Sorted),
    percentile(Sorted, 0.5, Med),
    percentile(Sorted, 0.99, P99),
    sum_list(Ts, Sum),
    Mean is Sum / N,
    json_write_dict(current_output,
                    _{n: N, median_us: Med, p99_us: P99, mean_us: Mean},
                    [width(0)]),
    nl.

time_one(C, _, Us) :-
    get_time(T0),
    bridge_request(C, _{type: ping}, _),
    get_time(T1),
    Us is (T1 - T0) * 1.0e6.

% Nearest-rank percentile of a sorted list.
percentile(Sorted, P, V) :-
    length(Sorted, N),
    K is max(1, ceiling(P * N)),
    nth1(K, Sorted, V).
