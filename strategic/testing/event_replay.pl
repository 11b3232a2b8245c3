/*  Replay of a recorded run's events through the strategic level's
    per-event work, for counting it: what the driver's loop does with one
    event frame (strategic/driver.pl loop/7 and bridge_client's reply
    path), without the sockets.

    swipl strategic/testing/event_replay.pl [--reps N] [--marks] [--log FILE]
                                            [--recording FILE]

    Per event frame: the reply's decode and checks (bridge_client's
    reply/3 and check_reply/4: schema_decode/2, the seq, the type),
    executive_step/5, the log lines (driver:write_log_line/2, to FILE or
    to a null stream), the next directive's seq and encode
    (schema_encode/2).  The first pass checks that every directive is the
    recording's, byte for byte; then N more passes (default 0) are timed:
    the inferences and CPU of each stage are printed, per event.

    --marks calls zmq_version/3 (which nothing else calls) between the
    stages, so that `valgrind --tool=callgrind --dump-before=pl_zmq_version`
    writes one profile per stage and event.

    The recording (default tests/data/five_pose_seed1_events.json) is the
    frames a live five_pose's driver received and sent.
*/
:- module(event_replay, [replay_recording/3]).
:- use_module(library(http/json)).
:- use_module(library(main), [argv_options/3]).
:- use_module(library(apply)).
:- use_module(library(lists)).
:- use_module('../search_paths').
:- use_module(phoenix(strategic/mission)).
:- use_module(phoenix(strategic/tank)).
:- use_module(phoenix(strategic/executive)).
:- use_module(phoenix(strategic/driver)).
:- use_module(phoenix(bridge/prolog/schema)).
:- use_module(phoenix(bridge/prolog/zmq)).

:- initialization(main, main).

paper_tank("-3.04,2.96,-3.0,3.0,0.5,0.25").

main :-
    current_prolog_flag(argv, Argv),
    argv_options(Argv, _, Opts),
    option_(reps, Opts, 0, Reps),
    option_(recording, Opts, 'tests/data/five_pose_seed1_events.json', RecFile),
    (   memberchk(marks(true), Opts) -> Marks = true ; Marks = false ),
    read_recording(RecFile, Events, Directives),
    (   memberchk(log(LogFile), Opts)
    ->  setup_call_cleanup(open(LogFile, write, Log, [encoding(utf8)]),
                           replay_recording(Events, Directives, Log),
                           close(Log))
    ;   null_stream(Log0),
        replay_recording(Events, Directives, Log0)
    ),
    null_stream(Null),
    length(Events, NE),
    format("~d events: the directives are the recording's~n", [NE]),
    (   Reps > 0
    ->  timed(Reps, Marks, Events, Null)
    ;   true
    ).

option_(Name, Opts, Default, V) :-
    Opt =.. [Name, V0],
    (   memberchk(Opt, Opts) -> V = V0 ; V = Default ).

null_stream(S) :- open_null_stream(S).

read_recording(File, Events, Directives) :-
    setup_call_cleanup(open(File, read, In, [encoding(utf8)]),
                       json_read_dict(In, D, [value_string_as(string)]),
                       close(In)),
    Events = D.events,
    Directives = D.directives.

five_pose(M) :-
    mission_file(five_pose, File),
    paper_tank(Text),
    tank_string(Text, Tank),
    mission_check(File, Tank, M0, []),
    M = M0.put(contacts, fault).

%!  replay_recording(+Events, +Directives, +Log) is det.
%
%   Step the executive through the recorded event frames, writing the log
%   lines to Log; every directive must be the recording's (the seq as
%   the live driver drew it), else error(replay_mismatch(Message), _).

replay_recording(Events, [D0Bytes|Directives], Log) :-
    five_pose(M),
    executive_init(M, S0),
    executive_initial_directive(S0, D0),
    encode(D0, 1, D0Bytes0),
    must_equal(D0Bytes0, D0Bytes, 1),
    replay(Events, Directives, 1, Log, false, S0).

replay([], [], _, _, _, _).
replay([Ev|Evs], Ds, Seq, Log, Marks, S0) :-
    event(Marks, Ev, Seq, Log, S0, S, D),
    (   D == none
    ->  Ds = [], Evs = []
    ;   Seq1 is Seq + 1,
        encode(D, Seq1, Bytes),
        Ds = [Want|Ds1],
        must_equal(Bytes, Want, Seq1),
        replay(Evs, Ds1, Seq1, Log, Marks, S)
    ).

% one event: decode and check the reply, step, log
event(Marks, Bytes, Seq, Log, S0, S, D) :-
    mark(Marks),
    bridge_client:reply([Bytes], Seq, Ev0),
    bridge_client:check_reply(Ev0, event, replay, Ev),
    mark(Marks),
    executive_step(S0, Ev, S, D, Logs),
    mark(Marks),
    maplist(write_log_line(Log), Logs),
    mark(Marks).

encode(D, Seq, Bytes) :-
    put_dict(seq, D, Seq, Msg),
    schema_encode(Msg, Bytes).

mark(false) :- !.
mark(true) :- zmq_version(_, _, _).

must_equal(B, B, _) :- !.
must_equal(B, Want, Seq) :-
    format(string(Msg), "directive ~d is ~s, the recording has ~s", [Seq, B, Want]),
    throw(error(replay_mismatch(Msg), _)).

% N timed passes; the stages' inferences and CPU per event
timed(Reps, Marks, Events, Log) :-
    five_pose(M),
    executive_init(M, S0),
    garbage_collect,
    statistics(inferences, I0), statistics(cputime, C0),
    forall(between(1, Reps, _), pass(Marks, Events, Log, S0)),
    statistics(inferences, I1), statistics(cputime, C1),
    length(Events, NE),
    N is Reps * NE,
    PerI is (I1 - I0) / N, PerUs is (C1 - C0) * 1.0e6 / N,
    format("~d passes: ~1f inferences, ~1f us CPU an event (with the directive's encode)~n",
           [Reps, PerI, PerUs]).

pass(Marks, Events, Log, S0) :-
    pass_(Events, 1, Marks, Log, S0).

pass_([], _, _, _, _).
pass_([Ev|Evs], Seq, Marks, Log, S0) :-
    event(Marks, Ev, Seq, Log, S0, S, D),
    (   D == none
    ->  true
    ;   Seq1 is Seq + 1,
        encode(D, Seq1, _),
        mark(Marks),
        pass_(Evs, Seq1, Marks, Log, S)
    ).
