:- module(zmq,
          [ zmq_context_new/1,        % -Context
            zmq_context_close/1,      % +Context
            zmq_default_context/1,    % -Context (one per process, never closed)
            zmq_socket_new/3,         % +Context, +Type, -Socket
            zmq_socket_new/2,         % +Type, -Socket (default context)
            zmq_socket_close/1,       % +Socket
            zmq_socket_is_open/1,     % +Socket
            zmq_setsockopt/2,         % +Socket, +Option
            zmq_getsockopt/2,         % +Socket, ?Option
            zmq_bind/3,               % +Socket, +Endpoint, -Bound
            zmq_connect/2,            % +Socket, +Endpoint
            zmq_disconnect/2,         % +Socket, +Endpoint
            zmq_send_multipart/2,     % +Socket, +Frames (waits as needed)
            zmq_send_multipart/3,     % +Socket, +Frames, +TimeoutMs
            zmq_recv_multipart/3,     % +Socket, -Frames, +TimeoutMs
            zmq_recv_multipart/4,     % +Socket, -Frames, +TimeoutMs, +Options
            zmq_poll_readable/3,      % +Sockets, +TimeoutMs, -Readable
            zmq_with_socket/4,        % +Type, -Socket, +Options, :Goal
            zmq_utf8_text/2,          % +Bytes, -Text (strict UTF-8 decoding)
            zmq_json_parse/2,         % +Bytes, -Term (strict JSON reader)
            zmq_float_text/2,         % +Float, -Text (write/2's text, in C)
            zmq_usual_plans/1,        % +Plans (the message types', for the two below)
            zmq_json_usual/2,         % +Dict, -Bytes (a usual message's JSON)
            zmq_json_usual_decode/2,  % +Bytes, -Dict (a usual message received)
            zmq_version/3             % -Major, -Minor, -Patch
          ]).
:- use_module(library(error)).
:- use_module(library(option)).
:- use_module(library(lists)).

/** <module> ZeroMQ sockets for SWI-Prolog

A thin binding of libzmq (bridge/c/zmq4pl.c, built as bridge/lib/zmq4pl.so
by `make lib`).  Contexts and sockets are blobs that are garbage collected
when unreachable (a collected socket is closed with linger 0 and never
blocks), but code should close them explicitly, preferably with
zmq_with_socket/4.

Rules:

  - A socket belongs to the thread that created it.  Using it from any
    other thread raises permission_error(use, zmq_socket, S); a closed
    socket raises existence_error(zmq_socket, S).
  - libzmq errors are raised as error(zmq_error(Name, Message), _), Name
    the lower-case errno symbol (eagain, efsm, eterm, einval, eaddrinuse,
    ...), Message a string from zmq_strerror().
  - Timeouts are in milliseconds: a non-negative integer or `infinite`.
    A wait polls in slices of 20 ms and handles signals in between, so
    Ctrl-C and thread_signal/2 interrupt any blocked send, receive or poll.
    In the interactive toplevel Ctrl-C brings up the usual interrupt
    prompt.  A non-interactive `swipl -g Goal` leaves SIGINT at the
    operating system's default (the process dies at once); a program that
    wants to clean up calls on_signal(int, _, throw) first, after which
    Ctrl-C raises error(signal(int, 2), _) out of the blocked call.
  - Frames.  A received frame is a string whose characters are the frame's
    bytes (ISO Latin-1; binary ROUTER identities survive) unless the
    receive asks for encoding(utf8), which decodes every frame as UTF-8
    (and raises representation_error(utf8) for a frame that is not).  A
    frame to send is text (string, atom, code or char list) whose
    characters are bytes (each < 256), bytes(Text) (the same) or
    utf8(Text), encoded as UTF-8.
  - Contexts are created with ZMQ_BLOCKY off: every socket starts with
    linger 0, so closing never waits for unsent messages.
*/

:- multifile user:file_search_path/2.
:- dynamic user:file_search_path/2.
:- prolog_load_context(directory, Dir),
   atom_concat(Dir, '/../lib', Lib),
   absolute_file_name(Lib, Abs),
   (   user:file_search_path(zmq_lib, Abs)
   ->  true
   ;   asserta(user:file_search_path(zmq_lib, Abs))
   ).

:- use_foreign_library(zmq_lib(zmq4pl)).

%!  zmq_context_new(-Context) is det.
%
%   Create a new libzmq context (a blob).  Close it with
%   zmq_context_close/1 once all its sockets are closed.

%!  zmq_context_close(+Context) is det.
%
%   Terminate Context.  Raises permission_error(close, zmq_context, C) if
%   a socket of Context is still open.  Closing twice is allowed.

%!  zmq_socket_new(+Context, +Type, -Socket) is det.
%
%   Create a socket of Type (req, rep, dealer, router, pub, sub, xpub,
%   xsub, push, pull, pair) in Context, owned by the calling thread.

%!  zmq_socket_close(+Socket) is det.
%
%   Close Socket (does not block; pending messages are dropped with linger
%   0).  Closing twice is allowed; closing from a thread that does not own
%   it raises permission_error(close, zmq_socket, S).

%!  zmq_socket_is_open(+Socket) is semidet.
%
%   True if Socket has not been closed.

%!  zmq_setsockopt(+Socket, +Option) is det.
%
%   Set a socket option.  Option is one of linger(Ms), sndhwm(N),
%   rcvhwm(N), immediate(Bool), req_relaxed(Bool), req_correlate(Bool),
%   router_mandatory(Bool), reconnect_ivl(Ms), reconnect_ivl_max(Ms),
%   sndbuf(Bytes), rcvbuf(Bytes), conflate(Bool), ipv6(Bool),
%   subscribe(Bytes), unsubscribe(Bytes), routing_id(Bytes).  Bool is
%   true/false or 1/0.

%!  zmq_getsockopt(+Socket, ?Option) is det.
%
%   Read a socket option: the integer options of zmq_setsockopt/2 plus
%   type(T) (libzmq's number) and rcvmore(B); routing_id(Bytes) and
%   last_endpoint(String).

%!  zmq_bind(+Socket, +Endpoint, -Bound) is det.
%
%   Bind Socket to Endpoint; Bound is the endpoint actually bound as a
%   string (ZMQ_LAST_ENDPOINT), so `tcp://127.0.0.1:*` yields the port the
%   operating system chose.

%!  zmq_connect(+Socket, +Endpoint) is det.
%
%   Connect Socket to Endpoint (asynchronous: libzmq reconnects by itself).

%!  zmq_disconnect(+Socket, +Endpoint) is det.
%
%   Undo zmq_connect/2.

%!  zmq_send_multipart(+Socket, +Frames, +TimeoutMs) is semidet.
%
%   Send the non-empty list Frames as one multipart message.  Every frame
%   is converted before the first is sent, so a bad frame never leaves a
%   partial message.  Fails if the message cannot be queued within
%   TimeoutMs (milliseconds or `infinite`).

%!  zmq_recv_multipart(+Socket, -Frames, +TimeoutMs, +Encoding) is semidet.
%
%   Receive one multipart message as a list of strings.  Encoding is
%   `octet` (characters are bytes) or `utf8`.  Fails if nothing arrives
%   within TimeoutMs (milliseconds or `infinite`).

%!  zmq_poll_readable(+Sockets, +TimeoutMs, -Readable) is det.
%
%   Wait until at least one of Sockets has a message or TimeoutMs passed.
%   Readable is the sublist of Sockets (same order) that can be read
%   without waiting; [] on timeout.

%!  zmq_utf8_text(+Bytes, -Text) is det.
%
%   Decode Bytes (text whose characters are bytes, e.g. an `octet` frame)
%   as strict UTF-8 into the string Text.  Raises
%   representation_error(utf8) if Bytes is not valid UTF-8 (overlong forms
%   and surrogates included) and representation_error(encoding) if a
%   character of Bytes is not a byte.

%!  zmq_json_parse(+Bytes, -Term) is det.
%
%   Parse Bytes (text whose characters are bytes, e.g. an `octet` frame),
%   holding one UTF-8 JSON value (RFC 8259), in C: an object becomes a dict
%   with atom keys, an array a list, a string a string, an integer an
%   integer (unbounded), any other number a float, true/false/null the
%   atoms.  Strict: raises error(syntax_error(json(Reason)),
%   json_position(ByteOffset)) for invalid UTF-8, NaN, Infinity, leading
%   zeros, `1.`, raw control characters in strings, bad escapes, lone
%   UTF-16 surrogates, numbers beyond the float range, duplicate keys,
%   trailing text and nesting deeper than 64.  Used by schema_decode/2
%   for the bridge's message payloads.

%!  zmq_float_text(+Float, -Text) is semidet.
%
%   Text is the string write/2 writes for Float, a finite float, while the
%   flag float_format has its default '' (the shortest digits that read
%   back; Ryu's algorithm in C, common/_shortest.h).  Fails for anything else
%   (an integer, a non-finite float, another float_format): the caller
%   then writes the number the Prolog way.  The JSON writers of the
%   bridge and the strategic level's log lines use it.

%!  zmq_usual_plans(+Plans) is det.
%
%   Register the plans of the message types for zmq_json_usual/2 and
%   zmq_json_usual_decode/2, replacing those registered before
%   (bridge/prolog/schema.pl registers every type's when it reads
%   bridge/schema.json): each zplan(NKeys, Type, MaxBytes, MaxString,
%   MaxList, Fields), NKeys the type's keys with type and seq, Fields
%   f(Name, Kind, Values) in schema order (Kind float, int, bool, string,
%   enum or float_list; Values the enum's atoms, else []).  A type not in
%   Plans, or whose plan has a name that is not printable ASCII (or has "
%   or \), is not taken by the two: its messages take the Prolog way.

%!  zmq_json_usual(+Dict, -Bytes) is semidet.
%
%   Bytes is the compact JSON of Dict, the usual message of a registered
%   type, as schema.pl's Prolog usual encoder writes it: type and seq
%   first, the fields in schema order, floats as write/2 writes them,
%   strings escaped to ASCII.  Fails, binding nothing, for any other Dict
%   (a missing or extra key, a value not already of its field's form, a
%   big integer, a value beyond the limits, a float_format flag set): the
%   caller then takes the Prolog way.

%!  zmq_json_usual_decode(+Bytes, -Dict) is semidet.
%
%   Bytes (an octet frame's text) is the JSON of the usual message of a
%   registered type (one object, exactly its keys, each once, every value
%   valid as it came, a non-negative seq within 64 bits); Dict is what
%   zmq_json_parse/2 and schema.pl's Prolog usual decoder make of it, type
%   and the enum values atoms.  Fails for anything else, binding nothing
%   (text that is not JSON included: the caller's Prolog way then names
%   what is wrong).

%!  zmq_version(-Major, -Minor, -Patch) is det.
%
%   Version of the libzmq this library runs on.

%!  zmq_send_multipart(+Socket, +Frames) is det.
%
%   As zmq_send_multipart/3, waiting as long as needed (interruptible).

zmq_send_multipart(Socket, Frames) :-
    zmq_send_multipart(Socket, Frames, infinite).

%!  zmq_recv_multipart(+Socket, -Frames, +TimeoutMs) is semidet.
%
%   As zmq_recv_multipart/4 with encoding `octet`: every frame is a string
%   of bytes.  Fails on timeout.

zmq_recv_multipart(Socket, Frames, TimeoutMs) :-
    zmq_recv_multipart(Socket, Frames, TimeoutMs, octet).

:- dynamic default_context/1.

%!  zmq_default_context(-Context) is det.
%
%   The process-wide context, created on first use and never terminated
%   (libzmq contexts are thread-safe).

zmq_default_context(Context) :-
    default_context(C0),
    !,
    Context = C0.
zmq_default_context(Context) :-
    with_mutex(zmq_default_context,
               (   default_context(C0)
               ->  true
               ;   zmq_context_new(C0),
                   assertz(default_context(C0))
               )),
    Context = C0.

%!  zmq_socket_new(+Type, -Socket) is det.
%
%   Create a socket of Type in the default context.

zmq_socket_new(Type, Socket) :-
    must_be(atom, Type),
    zmq_default_context(Context),
    zmq_socket_new(Context, Type, Socket).

%!  zmq_with_socket(+Type, -Socket, +Options, :Goal) is semidet.
%
%   Create a socket of Type in the default context, apply Options, run
%   Goal once and close the socket whatever happens (success, failure,
%   exception), by setup_call_cleanup/3.  Options:
%
%     - bind(+Endpoint, -Bound): bind, unifying the bound endpoint
%     - connect(+Endpoint): connect
%     - any socket option of zmq_setsockopt/2, applied first
%
%   Goal's determinism is kept: the socket is closed when Goal's last
%   solution is found or its choicepoint is cut.

:- meta_predicate zmq_with_socket(+, -, +, 0).

zmq_with_socket(Type, Socket, Options, Goal) :-
    must_be(atom, Type),
    must_be(list, Options),
    setup_call_cleanup(
        zmq_socket_new(Type, Socket),
        ( socket_options(Options, Socket),
          call(Goal)
        ),
        zmq_socket_close(Socket)).

socket_options(Options, Socket) :-
    partition(is_link_option, Options, Links, SockOpts),
    forall(member(O, SockOpts), zmq_setsockopt(Socket, O)),
    links(Links, Socket).

is_link_option(bind(_, _)).
is_link_option(connect(_)).

links([], _).
links([bind(Endpoint, Bound)|T], Socket) :-
    zmq_bind(Socket, Endpoint, Bound),
    links(T, Socket).
links([connect(Endpoint)|T], Socket) :-
    zmq_connect(Socket, Endpoint),
    links(T, Socket).

:- multifile prolog:error_message//1.

prolog:error_message(zmq_error(Name, Message)) -->
    [ 'ZeroMQ error ~w: ~w'-[Name, Message] ].
