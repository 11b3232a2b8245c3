:- module(strategic_test_support,
          [ with_fake_tactical/4      % +Events, -Endpoint, -RecordFile, :Goal
          ]).
:- use_module(library(process)).
:- use_module(library(readutil)).
:- use_module(library(http/json)).
:- use_module(bridge_test_support, [repo_root/1]).

/** <module> The scripted tactical peer for the strategic level's suites

Starts strategic/testing/fake_tactical.py (a pyzmq ROUTER that answers
every directive with the next scripted event, checks each directive against
bridge/schema.json and records it) around a goal, for the driver's and the
console's suites.
*/

:- meta_predicate with_fake_tactical(+, -, -, 0).

%!  with_fake_tactical(+Events:list(dict), -Endpoint:atom, -RecordFile:atom, :Goal) is semidet.
%
%   Write Events (the script, one event a directive) to a temporary file,
%   start the fake tactical peer on it, wait for its `READY <endpoint>`
%   line and call Goal with Endpoint bound.  RecordFile is where the peer
%   writes each directive it received, one JSON object a line.  The peer
%   is killed and the script deleted however Goal ends.

with_fake_tactical(Events, Ep, Rec, Goal) :-
    repo_root(Root),
    tmp_file(script, Script), tmp_file(record, Rec),
    setup_call_cleanup(open(Script, write, S), json_write_dict(S, Events), close(S)),
    directory_file_path(Root, '.venv/bin/python', Py),
    directory_file_path(Root, 'strategic/testing/fake_tactical.py', Peer),
    setup_call_cleanup(
        % a long linger: the peer is killed below when the goal is done, and a
        % driver started as a new process may take seconds to load on a busy
        % machine (the peer's default of 3 s without a request could pass first)
        process_create(Py, [Peer, '--script', Script, '--record', Rec, '--linger-s', '120'],
                       [stdout(pipe(Out)), process(PID)]),
        ( read_line_to_string(Out, Line),
          split_string(Line, " ", "", ["READY", EpS]),
          atom_string(Ep, EpS),
          call(Goal) ),
        ( catch(process_kill(PID), _, true),
          process_wait(PID, _),
          close(Out),
          delete_file(Script) )).
