:- module(bridge_test_support,
          [ repo_root/1,              % -Dir
            start_peer/3,             % +Args, -Endpoint, -Peer
            stop_peer/1,              % +Peer
            with_peer/3,              % +Args, -Endpoint, :Goal
            fd_count/1,               % -N
            fd_count_settled/4,       % +Fd0, +Slack, +TimeoutS, -Fd1
            vm_rss_kb/1,              % -KB
            within/2                  % +Seconds, :Goal
          ]).
:- use_module(library(process)).
:- use_module(library(readutil)).
:- use_module(library(time)).
:- use_module(library(lists)).

/** <module> Helpers for the bridge test suites

Starts the raw pyzmq peer tests/peers/echo_peer.py (independent of the
Prolog code under test), measures open file descriptors and resident
memory of this process, and bounds blocking goals in time.
*/

:- prolog_load_context(directory, Dir),
   directory_file_path(Dir, '../..', Root0),
   absolute_file_name(Root0, Root),
   asserta(root(Root)).

%!  repo_root(-Dir) is det.
repo_root(Dir) :- root(Dir).

%!  start_peer(+Args, -Endpoint, -Peer) is det.
%
%   Start echo_peer.py with the command-line Args (list of atoms) and wait
%   for its `READY <endpoint>` line.
start_peer(Args, Endpoint, peer(PID, Out)) :-
    root(Root),
    directory_file_path(Root, '.venv/bin/python', Py),
    directory_file_path(Root, 'tests/peers/echo_peer.py', Script),
    process_create(Py, [Script|Args],
                   [stdout(pipe(Out)), process(PID)]),
    read_line_to_string(Out, Line),
    (   split_string(Line, " ", "", ["READY", E])
    ->  atom_string(Endpoint, E)
    ;   process_kill(PID),
        process_wait(PID, _),
        throw(error(peer_failed(Line), _))
    ).

%!  stop_peer(+Peer) is det.
stop_peer(peer(PID, Out)) :-
    catch(process_kill(PID, term), _, true),
    process_wait(PID, _),
    close(Out).

:- meta_predicate with_peer(+, -, 0), within(+, 0).

%!  with_peer(+Args, -Endpoint, :Goal) is semidet.
with_peer(Args, Endpoint, Goal) :-
    setup_call_cleanup(start_peer(Args, Endpoint, Peer),
                       once(Goal),
                       stop_peer(Peer)).

%!  fd_count(-N) is det.
%
%   Number of open file descriptors of this process (/proc/self/fd).
fd_count(N) :-
    directory_files('/proc/self/fd', Es),
    exclude([E]>>memberchk(E, ['.', '..']), Es, Fds),
    length(Fds, N).

%!  fd_count_settled(+Fd0, +Slack, +TimeoutS, -Fd1) is det.
%
%   Fd1 is this process's open descriptor count once it is below Fd0 +
%   Slack, looked at every 50 ms; or the last count when TimeoutS seconds
%   have passed first.  Descriptors of sockets that were closed or
%   collected go away when libzmq's reaper thread gets to them, which on a
%   loaded machine may take longer than any fixed sleep: a leak shows as a
%   count that never settles.
fd_count_settled(Fd0, Slack, TimeoutS, Fd1) :-
    get_time(T0),
    Deadline is T0 + TimeoutS,
    fd_settle_(Fd0, Slack, Deadline, Fd1).

fd_settle_(Fd0, Slack, Deadline, Fd1) :-
    fd_count(N),
    (   N - Fd0 < Slack
    ->  Fd1 = N
    ;   get_time(Now),
        Now >= Deadline
    ->  Fd1 = N
    ;   sleep(0.05),
        fd_settle_(Fd0, Slack, Deadline, Fd1)
    ).

%!  vm_rss_kb(-KB) is det.
%
%   Resident set size of this process, kB (VmRSS of /proc/self/status).
vm_rss_kb(KB) :-
    read_file_to_string('/proc/self/status', S, []),
    split_string(S, "\n", "", Lines),
    member(L, Lines),
    split_string(L, ":", " \t", ["VmRSS", V]),
    split_string(V, " ", " ", [Num|_]),
    number_string(KB, Num),
    !.

%!  within(+Seconds, :Goal) is semidet.
%
%   once(Goal), raising time_limit_exceeded after Seconds (so a blocking
%   bug fails the test instead of hanging the suite).  plunit of
%   SWI-Prolog 9.0.4 has no timeout(...) test option.
within(Seconds, Goal) :-
    call_with_time_limit(Seconds, Goal).
