:- module(bridge_client,
          [ bridge_open/3,            % +Endpoint, -Client, +Options
            bridge_request/3,         % +Client, +Request, -Reply
            bridge_request/4,         % +Client, +Request, -Reply, +Options
            bridge_close/1            % +Client
          ]).
:- use_module(library(error)).
:- use_module(library(option)).
:- use_module(zmq).
:- use_module(schema).

/** <module> Request/reply client of a bridge service (Lazy Pirate)

The client of the zguide's "Lazy Pirate" pattern (reliable request-reply,
chapter 4): a REQ socket connected to one service; a request that gets no
reply within the timeout is re-sent on a fresh socket (the old one is
closed with linger 0, which discards the lost request), up to `retries`
more times; then the client gives up with
error(bridge_timeout(Endpoint, Tries), _).

```
?- bridge_open('tcp://127.0.0.1:5555', C, []),
   bridge_request(C, _{type: ping}, Reply),
   bridge_close(C).
Reply = _{type: pong, seq: 1, service: "echo", pid: 4242}.
```

  - Every request gets a fresh sequence number (`seq`, unique in the
    process); the request is checked against the schema before it is sent
    (schema_encode/2).
  - A reply must be a single frame that decodes and validates
    (schema_decode/2; otherwise error(bridge_error(Reason, Field), _)), and
    its type must be the request's declared reply type or `error`.  An
    `error` reply throws error(bridge_refused(Reason, Field), _) (Reason a
    string, Field an atom).
  - A reply whose seq does not match is stale: it is discarded and the
    request is re-sent on a fresh socket, which counts as a try.  (libzmq
    REQ sockets already drop replies to earlier requests, so this only
    happens with a misbehaving service.)
  - One socket per thread: a client belongs to the thread that opened it;
    using it from another thread raises permission_error(use,
    bridge_client, C).  A closed client raises existence_error(bridge_client,
    C).
  - The client connects only to the endpoint it is given, and nothing
    received is ever called.
*/

:- thread_local client_socket/2.         % Id, Socket

%!  bridge_open(+Endpoint, -Client, +Options) is det.
%
%   Connect a client to the service at Endpoint (e.g.
%   'tcp://127.0.0.1:41234').  Options:
%
%     - timeout(+Seconds): how long one try waits for the reply
%       (number > 0, s, or `infinite`); default 2.5
%     - retries(+N): how many times an unanswered request is re-sent
%       (integer >= 0), so at most 1+N tries; default 3
%
%   Client is an opaque term; close it with bridge_close/1.

bridge_open(Endpoint, Client, Options) :-
    must_be(text, Endpoint),
    must_be(list, Options),
    check_options(Options),
    option(timeout(Seconds), Options, 2.5),
    option(retries(Retries), Options, 3),
    timeout_ms(Seconds, TimeoutMs),
    flag(bridge_client_id, Id0, Id0+1),
    Id is Id0 + 1,
    thread_self(Me),
    atom_string(EndpointA, Endpoint),
    Client = bridge_client(Id, EndpointA, Me, TimeoutMs, Retries),
    new_socket(EndpointA, Socket),
    assertz(client_socket(Id, Socket)).

check_options([]).
check_options([H|T]) :-
    (   H = timeout(S)
    ->  (   S == infinite
        ->  true
        ;   number(S), S > 0
        ->  true
        ;   type_error(positive_number, S)
        )
    ;   H = retries(N)
    ->  must_be(nonneg, N)
    ;   domain_error(bridge_option, H)
    ),
    check_options(T).

timeout_ms(infinite, infinite) :- !.
timeout_ms(Seconds, Ms) :-
    Ms is max(1, round(Seconds * 1000)).

new_socket(Endpoint, Socket) :-
    zmq_socket_new(req, Socket),
    catch(zmq_connect(Socket, Endpoint), E,
          ( zmq_socket_close(Socket), throw(E) )).

%!  bridge_close(+Client) is det.
%
%   Close the client's socket (linger 0: an unanswered request is
%   dropped).  Closing twice is allowed.

bridge_close(Client) :-
    client_id(Client, Id),
    (   retract(client_socket(Id, Socket))
    ->  zmq_socket_close(Socket)
    ;   true
    ).

client_id(Client, Id) :-
    (   Client = bridge_client(Id, _, Owner, _, _)
    ->  true
    ;   type_error(bridge_client, Client)
    ),
    thread_self(Me),
    (   Owner == Me
    ->  true
    ;   permission_error(use, bridge_client, Client)
    ).

%!  bridge_request(+Client, +Request, -Reply) is det.
%
%   bridge_request/4 with the client's options.

bridge_request(Client, Request, Reply) :-
    bridge_request(Client, Request, Reply, []).

%!  bridge_request(+Client, +Request, -Reply, +Options) is det.
%
%   Send Request (a dict with `type` and the declared fields; `seq` is
%   added) and return the validated Reply dict.  Options override the
%   client's timeout(Seconds) (`infinite` waits as long as it takes: the
%   wait stays interruptible by signals) and retries(N) for this call.
%
%   @throws error(bridge_timeout(Endpoint, Tries), _) if no try got a
%           reply
%   @throws error(bridge_refused(Reason, Field), _) on an `error` reply
%   @throws error(bridge_error(Reason, Field), _) if Request or the reply
%           does not conform to the schema

bridge_request(Client, Request, Reply, Options) :-
    client_id(Client, Id),
    Client = bridge_client(_, Endpoint, _, DefTimeout, DefRetries),
    (   client_socket(Id, _)
    ->  true
    ;   existence_error(bridge_client, Client)
    ),
    (   Options == []
    ->  TimeoutMs = DefTimeout, Retries = DefRetries
    ;   must_be(list, Options),
        check_options(Options),
        (   option(timeout(S), Options) -> timeout_ms(S, TimeoutMs)
        ;   TimeoutMs = DefTimeout
        ),
        option(retries(Retries), Options, DefRetries)
    ),
    (   is_dict(Request), get_dict(type, Request, Type), atom(Type),
        schema_reply_type(Type, ReplyType0)
    ->  ReplyType = ReplyType0
    ;   is_dict(Request), get_dict(type, Request, Type)
    ->  format(string(R), "~q is not a request type (it has no reply)",
               [Type]),
        throw(error(bridge_error(R, type), _))
    ;   throw(error(bridge_error("request has no type", type), _))
    ),
    flag(bridge_seq, Seq0, Seq0+1),
    Seq is Seq0 + 1,
    put_dict(seq, Request, Seq, Msg),
    schema_encode(Msg, Bytes),
    Tries is 1 + Retries,
    attempt(1, Tries, Id, Endpoint, Bytes, Seq, ReplyType, TimeoutMs,
            Reply).

attempt(N, Tries, Id, Endpoint, Bytes, Seq, ReplyType, TimeoutMs, Reply) :-
    client_socket(Id, Socket),
    (   exchange(Socket, Id, Endpoint, Bytes, TimeoutMs, Frames),
        reply(Frames, Seq, Reply0)
    ->  check_reply(Reply0, ReplyType, Endpoint, Reply)
    ;   reconnect(Id, Endpoint, Socket),
        (   N < Tries
        ->  N1 is N + 1,
            attempt(N1, Tries, Id, Endpoint, Bytes, Seq, ReplyType,
                    TimeoutMs, Reply)
        ;   throw(error(bridge_timeout(Endpoint, Tries), _))
        )
    ).

% exchange(+Socket, +Id, +Endpoint, +Bytes, +TimeoutMs, -Frames) is semidet.
% Send and wait for the reply; fails on timeout.  If the wait is
% interrupted (signal, thread_signal/2), the REQ socket would be left
% waiting for a reply, so it is replaced by a fresh one before the
% exception goes on: the client stays usable.
exchange(Socket, Id, Endpoint, Bytes, TimeoutMs, Frames) :-
    catch(( zmq_send_multipart(Socket, [Bytes], TimeoutMs),
            zmq_recv_multipart(Socket, Frames, TimeoutMs)
          ),
          E,
          ( reconnect(Id, Endpoint, Socket),
            throw(E) )).

% reply(+Frames, +Seq, -Reply) is semidet: fails for a stale reply.
reply([Bytes], Seq, Reply) :-
    !,
    schema_decode(Bytes, Reply),
    get_dict(seq, Reply, Seq).
reply(Frames, _, _) :-
    length(Frames, N),
    format(string(R), "reply has ~d frames, expected 1", [N]),
    throw(error(bridge_error(R, ''), _)).

check_reply(Reply0, ReplyType, Endpoint, Reply) :-
    get_dict(type, Reply0, Type),
    (   Type == ReplyType
    ->  Reply = Reply0
    ;   Type == error
    ->  get_dict(reason, Reply0, Reason),
        get_dict(field, Reply0, FieldS),
        atom_string(Field, FieldS),
        throw(error(bridge_refused(Reason, Field),
                    context(bridge_request/3, Endpoint)))
    ;   format(string(R), "reply type ~w, expected ~w", [Type, ReplyType]),
        throw(error(bridge_error(R, type), _))
    ).

% Lazy Pirate: drop the socket that lost a request, open a fresh one.
reconnect(Id, Endpoint, Old) :-
    retract(client_socket(Id, Old)),
    zmq_socket_close(Old),
    new_socket(Endpoint, New),
    assertz(client_socket(Id, New)).

:- multifile prolog:error_message//1.

prolog:error_message(bridge_timeout(Endpoint, Tries)) -->
    [ 'no reply from ~w after ~d tries'-[Endpoint, Tries] ].
prolog:error_message(bridge_refused(Reason, Field)) -->
    (   { Field == '' }
    ->  [ 'request refused by the service: ~w'-[Reason] ]
    ;   [ 'request refused by the service: ~w (field ~w)'-[Reason, Field] ]
    ).
