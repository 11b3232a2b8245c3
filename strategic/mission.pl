/*  Mission files: reading and validation.

    A mission file is data, never code: it is read term by term with
    read_term/3 and is NEVER consulted or called.  A directive (:- ...),
    any clause other than the four mission facts, a variable, or a syntax
    error is refused with the file and line.  See strategic/README.md for
    the language.
*/

:- module(mission,
          [ validate_mission/2,         % +File, -Mission
            validate_mission/3,         % +File, +Tank, -Mission
            mission_check/4,            % +File, +Tank, -Mission, -Errors
            default_tank/1,             % -Tank
            mission_parameter/2,        % ?Name, ?Value
            mission_file/2,             % +FileOrName, -File
            mission_phase/3,            % +Mission, ?Name, -Phase
            terminal/1,                 % ?Terminal
            outcome/1,                  % ?Outcome
            command_outcomes/4,         % +Command, +Options, -Required, -Possible
            mission_error_text/2,       % +MissionError, -String
            print_mission_errors/2      % +Stream, +Errors
          ]).
:- use_module(library(error)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(pairs)).
:- use_module(library(readutil)).
:- use_module(library(ugraphs)).
:- use_module(search_paths).
:- use_module(completion).
:- use_module(error_text).

/** <module> Mission loading and validation

A validated Mission is a dict

    mission{name: Name, file: File, description: Text, budget: Budget,
            completion: Completion, initial: Phase, phases: Phases,
            surface_time_limit: SurfaceS}

where Budget is a float (s) or `none`, Completion the mission-level eq 27
settings (completion:completion_defaults/1 overridden by the file's
completion/1 fact), SurfaceS the failure safe state's surfacing limit (s,
config/mission_defaults.json surface_time_limit_s), and Phases a list of

    phase{name: Name, command: Command, options: Options,
          successors: Successors, completion: Completion, line: Line}

with Command normalised to floats in SI units (dive(DepthM), sweep,
pose(X, Y, PsiRad), station(X, Y, PsiRad, DurationS), surface,
wait(Seconds)), Options a list of time_limit(S), no_progress(S) and
Successors a list of Outcome-Next pairs.

Errors are terms mission_error(File, Line, Message) (Message a string),
printed as File:Line: Message.
*/

%!  mission_parameter(?Name, ?Value) is nondet.
%
%   The validator's tunables:
%
%     - wall_margin_m (0.05): a pose's centre of mass and its sonar head
%       must be at least this far from every tank wall.
%     - max_depth_m (1.8): deepest allowed dive depth (the tank's usable
%       depth); a depth must lie in 0..max_depth_m.
%     - keep_out_margin_m (config/mission_defaults.json, 0.25): a pose's
%       centre of mass and its sonar head
%       must lie outside the cylinder's keep-out circle, of radius the
%       cylinder's plus this margin (0.25 + 0.25 = 0.5 m in the paper's
%       tank; below 0.7 m, so that every pose whose centre of mass is at
%       least 1.2 m from the cylinder is accepted at any heading with the
%       head 0.5 m ahead).
%     - cylinder_radius_m (0.25): the cylinder's radius when the tank is
%       given as tank/5 (without it; the paper's 0.5 m diameter).
%     - max_file_bytes (10485760): a larger mission file is refused
%       unread (10 MiB).
%     - max_clauses (2000): reading stops, with an error at its line, at
%       the clause after this many (a mission has a handful of facts).
%     - max_errors (100): reading stops after this many errors.
%     - max_list_length (64): a longer option or successor list is refused
%       unchecked (a valid one has fewer elements than there are option
%       names or outcomes).
%     - max_message_chars (400): a longer error message is cut there (it
%       may quote a large term of the file).
%     - max_located_chars (65536): the errors of a longer clause are
%       given at its first line, not at the line of the part at fault.
%
%   The limits bound the validator's work: any file is read, checked and
%   refused or accepted in time linear in its size.

mission_parameter(wall_margin_m, 0.05).
mission_parameter(max_depth_m, 1.8).
mission_parameter(keep_out_margin_m, M) :-
    mission_defaults(D),
    M = D.keep_out_margin_m.
mission_parameter(cylinder_radius_m, 0.25).
mission_parameter(max_file_bytes, 10485760).
mission_parameter(max_clauses, 2000).
mission_parameter(max_errors, 100).
mission_parameter(max_list_length, 64).
mission_parameter(max_message_chars, 400).
mission_parameter(max_located_chars, 65536).

%!  default_tank(-Tank) is det.
%
%   The tank of docs/MODEL.md section 8, tank(Xmin, Xmax, Ymin, Ymax,
%   SonarX, CylinderR) in metres: walls at X = -3.04 and 2.96, Y = -3 and 3
%   in the navigation frame (origin at the cylinder's centre), sonar head
%   0.5 m ahead of the centre of mass, cylinder radius 0.25 m.  A tank may
%   also be given as tank/5, without the radius (then
%   mission_parameter(cylinder_radius_m)).

default_tank(tank(-3.04, 2.96, -3.0, 3.0, 0.5, 0.25)).

%!  terminal(?Terminal) is nondet.
%
%   The terminal successors: success and failure.

terminal(success).
terminal(failure).

%!  outcome(?Outcome) is nondet.
%
%   The outcomes a phase can end with.

outcome(reached).
outcome(target_found).
outcome(target_lost).
outcome(timeout).
outcome(no_progress).
outcome(fault).
outcome(contact).
outcome(abort).

%!  command_outcomes(+Command, +Options, -Required, -Possible) is det.
%
%   Required are the outcomes a phase with Command and Options must route
%   (the validator refuses a phase that leaves one without a successor);
%   Possible are all the outcomes it may route (routing any other is an
%   error, it could never happen).  Every command can fail with `fault`,
%   end with a `contact` (the vehicle touched a wall or the cylinder) and be
%   stopped with `abort`; contact and abort need not be routed (an unrouted
%   contact takes the fault path, an unrouted abort goes to the failure
%   safe state).  time_limit(S) adds `timeout`,
%   no_progress(S) adds `no_progress` to both sets.
%
%     | command          | required besides fault (and timeout, no_progress) |
%     | dive(D)          | reached (depth reached)                           |
%     | sweep            | target_found                                      |
%     | pose(X,Y,Psi)    | reached (eq 27), target_lost                      |
%     | station(X,Y,P,S) | reached (after S seconds), target_lost            |
%     | surface          | reached (surfaced)                                |
%     | wait(S)          | reached (after S seconds)                         |

command_outcomes(Command, Options, Required, Possible) :-
    command_kind(Command, Kind),
    kind_outcomes(Kind, Base),
    (   memberchk(time_limit(_), Options) -> T = [timeout] ; T = [] ),
    (   memberchk(no_progress(_), Options) -> N = [no_progress] ; N = [] ),
    append([Base, [fault], T, N], Required),
    append(Required, [contact, abort], Possible).

kind_outcomes(dive,    [reached]).
kind_outcomes(sweep,   [target_found]).
kind_outcomes(pose,    [reached, target_lost]).
kind_outcomes(station, [reached, target_lost]).
kind_outcomes(surface, [reached]).
kind_outcomes(wait,    [reached]).

command_kind(Command, Kind) :-
    (   atom(Command) -> Kind = Command ; functor(Command, Kind, _) ).

%!  mission_file(+FileOrName, -File) is det.
%
%   File is the absolute path of a mission given as a file path, or as a
%   bare name (an atom without '/' and extension) looked up as
%   missions/Name.pl in the project root.  Raises existence_error(mission,
%   FileOrName) when there is no such file.

mission_file(Spec, File) :-
    must_be(atomic, Spec),
    atom_string(A, Spec),
    (   exists_file(A)
    ->  absolute_file_name(A, File)
    ;   \+ sub_atom(A, _, _, _, '/'),
        file_name_extension(A, '', A),
        project_root(Root),
        format(atom(F), '~w/missions/~w.pl', [Root, A]),
        exists_file(F)
    ->  File = F
    ;   existence_error(mission, Spec)
    ).


%!  mission_phase(+Mission, ?Name, -Phase) is semidet.
%
%   Phase is the phase dict called Name in Mission.

mission_phase(Mission, Name, Phase) :-
    member(Phase, Mission.phases),
    Phase.name == Name,
    !.

%!  validate_mission(+File, -Mission) is det.
%
%   validate_mission/3 with default_tank/1.

validate_mission(File, Mission) :-
    default_tank(Tank),
    validate_mission(File, Tank, Mission).

%!  validate_mission(+File, +Tank, -Mission) is det.
%
%   Read and validate the mission in File for a tank Tank = tank(Xmin,
%   Xmax, Ymin, Ymax, SonarX) (m).  Raises error(mission_invalid(File,
%   Errors), _) with every error found (see mission_check/4), or
%   existence_error(file, File) if File does not exist.

validate_mission(File, Tank, Mission) :-
    mission_check(File, Tank, Mission0, Errors),
    (   Errors == []
    ->  Mission = Mission0
    ;   throw(error(mission_invalid(File, Errors), _))
    ).

%!  mission_check(+File, +Tank, -Mission, -Errors:list) is det.
%
%   Errors is the list of all mission_error(File, Line, Message) terms of
%   File, in line order; when it is empty Mission is the validated mission
%   dict, otherwise Mission is left unbound.  Tank is checked first
%   (type_error/domain_error on a malformed tank: that is the caller's
%   error, not the mission's).

mission_check(File0, Tank, Mission, Errors) :-
    must_be(atomic, File0),
    check_tank(Tank),
    atom_string(File, File0),
    (   exists_file(File)
    ->  true
    ;   existence_error(file, File)
    ),
    tank6(Tank, Tank6),
    Ctx = ctx(File, Tank6),
    read_and_check_clauses(File, Ctx, Facts, ReadErrors, ClauseErrors),
    (   ReadErrors == []
    ->  global_checks(Facts, Ctx, GlobalErrors)
    ;   GlobalErrors = []           % a clause is missing: graph checks would mislead
    ),
    append([ReadErrors, ClauseErrors, GlobalErrors], Errors0),
    sort(0, @=<, Errors0, Errors1),
    predsort(by_line, Errors1, Errors),
    (   Errors == []
    ->  build_mission(File, Facts, Mission)
    ;   true
    ).

by_line(Order, mission_error(_, L1, M1), mission_error(_, L2, M2)) :-
    compare(Order0, L1, L2),
    (   Order0 == (=) -> compare(Order, M1, M2) ; Order = Order0 ).

check_tank(Tank) :-
    must_be(compound, Tank),
    (   tank6(Tank, tank(X0, X1, Y0, Y1, S, R))
    ->  true
    ;   type_error(tank, Tank)
    ),
    maplist([V]>>must_be(number, V), [X0, X1, Y0, Y1, S, R]),
    (   X0 < X1, Y0 < Y1, S >= 0, R > 0
    ->  true
    ;   domain_error(tank(xmin<xmax, ymin<ymax, sonar_x>=0, cylinder_r>0), Tank)
    ).

%   tank6(+Tank, -Tank6): tank/6, from tank/5 with the default cylinder radius
tank6(tank(X0, X1, Y0, Y1, S, R), tank(X0, X1, Y0, Y1, S, R)).
tank6(tank(X0, X1, Y0, Y1, S), tank(X0, X1, Y0, Y1, S, R)) :-
    mission_parameter(cylinder_radius_m, R).

                 /*******************************
                 *            READING           *
                 *******************************/

%   read_and_check_clauses(+File, +Ctx, -Facts, -ReadErrors, -ClauseErrors)
%   Read every clause of File (read_clauses/4) and check each one
%   (check_clauses/5), on one stream.

read_and_check_clauses(File, Ctx, Facts, ReadErrors, ClauseErrors) :-
    size_file(File, Bytes),
    mission_parameter(max_file_bytes, MaxBytes),
    (   Bytes > MaxBytes
    ->  Facts = [], ClauseErrors = [],
        format(string(Msg), "the file has ~D bytes, more than the ~D a mission file may have",
               [Bytes, MaxBytes]),
        ReadErrors = [mission_error(File, 1, Msg)]
    ;   setup_call_cleanup(
            open(File, read, In, [encoding(utf8), reposition(true)]),
            ( read_clauses(In, File, Clauses, ReadErrors),
              check_clauses(Clauses, In, Ctx, Facts, ClauseErrors) ),
            close(In))
    ).

%   read_clauses(+In, +File, -Clauses, -Errors)
%   Clauses is a list of clause(Term, Line, Start-End, none) (Start the
%   stream position of the term, End the character count after it);
%   nothing is executed.  Reading stops at the clause after max_clauses,
%   after max_errors errors, or at an error that is not a syntax error
%   (the stream cannot be trusted after it).  The terms are read without
%   their subterm positions (costly for a large term); check_clauses/5
%   reads the clauses that are not too long again with them.

read_clauses(In, File, Clauses, Errors) :-
    read_all(In, File, 0, 0, Clauses, Errors).

%   read_all(+In, +File, +NClauses, +NErrors, -Clauses, -Errors)
read_all(In, File, NC, NE, Clauses, Errors) :-
    mission_parameter(max_errors, MaxE),
    mission_parameter(max_clauses, MaxC),
    catch(read_term(In, T, [ term_position(TP), variable_names(Vs), syntax_errors(error) ]),
          E, true),
    (   nonvar(E)
    ->  syntax_error_line(E, File, In, Line, Msg),
        Errors = [mission_error(File, Line, Msg)|Errors1],
        NE1 is NE + 1,
        (   ( E \= error(syntax_error(_), _) ; at_end_of_stream(In) )
        ->  Clauses = [], Errors1 = []
        ;   NE1 >= MaxE
        ->  Clauses = [], too_many_errors(File, In, Errors1)
        ;   read_all(In, File, NC, NE1, Clauses, Errors1)
        )
    ;   T == end_of_file
    ->  Clauses = [], Errors = []
    ;   stream_position_data(line_count, TP, Line),
        NC >= MaxC
    ->  Clauses = [],
        format(string(Msg), "more than ~D clauses: reading stopped here (a mission has a handful of facts)",
               [MaxC]),
        Errors = [mission_error(File, Line, Msg)]
    ;   stream_position_data(line_count, TP, Line),
        (   Vs \== []
        ->  maplist([N=_, N]>>true, Vs, Names),
            atomic_list_concat(Names, ', ', NamesA),
            format(string(Msg), "variables are not allowed in a mission file (~w)",
                   [NamesA]),
            Errors = [mission_error(File, Line, Msg)|Errors1],
            NE1 is NE + 1,
            Clauses = Clauses1
        ;   character_count(In, End),
            Clauses = [clause(T, Line, TP-End, none)|Clauses1],
            Errors = Errors1,
            NE1 = NE
        ),
        NC1 is NC + 1,
        (   NE1 >= MaxE
        ->  Clauses1 = [], too_many_errors(File, In, Errors1)
        ;   read_all(In, File, NC1, NE1, Clauses1, Errors1)
        )
    ).

too_many_errors(File, In, [mission_error(File, Line, Msg)]) :-
    line_count(In, Line),
    mission_parameter(max_errors, MaxE),
    format(string(Msg), "~D errors: reading stopped here", [MaxE]).

syntax_error_line(error(syntax_error(What), Ctx), _File, In, Line, Msg) :- !,
    (   Ctx = file(_, L, _, _) -> Line = L
    ;   Ctx = stream(_, L, _, _) -> Line = L
    ;   line_count(In, Line)
    ),
    format(string(Msg), "syntax error: ~w", [What]).
syntax_error_line(E, File, In, Line, Msg) :-
    line_count(In, Line),
    error_text(E, Text),
    format(string(Msg), "cannot read ~w: ~s", [File, Text]).

%   with_positions(+Clause, +In, -Located)
%   Clause read again from In with its subterm positions, as
%   clause(Term, Line, SubPos, lines_of(0, Line, NLs)): NLs holds the
%   offsets of the clause text's newlines, as the arguments of one
%   compound for a binary search (pos_line/4).  Fails for a clause longer
%   than max_located_chars (its errors stay at its first line).

with_positions(clause(_, Line, TP-End, none), In, clause(T, Line, SP, lines_of(0, Line, NLs))) :-
    stream_position_data(char_count, TP, Start),
    Len is End - Start,
    mission_parameter(max_located_chars, Max),
    Len =< Max,
    set_stream_position(In, TP),
    read_string(In, Len, Text),
    findall(I, sub_string(Text, I, 1, _, "\n"), Offs),
    compound_name_arguments(NLs, nl, Offs),
    term_string(T, Text, [subterm_positions(SP)]).

%   Line of a subterm position; Default when the position is unknown.
pos_line(_, none, Default, Line) :- !,
    Line = Default.
pos_line(Pos, lines_of(Start, Line0, NLs), Default, Line) :-
    (   compound(Pos), arg(1, Pos, From), integer(From), From >= Start
    ->  Rel is From - Start,
        compound_name_arity(NLs, _, N),
        count_below(NLs, Rel, 0, N, Before),
        Line is Line0 + Before
    ;   Line = Default
    ).

%   count_below(+NLs, +Rel, +Lo, +Hi, -Count): Count arguments of the
%   ascending NLs are < Rel, knowing that it lies in Lo..Hi.
count_below(_, _, Lo, Hi, Count) :-
    Lo >= Hi, !,
    Count = Lo.
count_below(NLs, Rel, Lo, Hi, Count) :-
    Mid is (Lo + Hi) // 2,
    I is Mid + 1,
    arg(I, NLs, Off),
    (   Off < Rel
    ->  count_below(NLs, Rel, I, Hi, Count)
    ;   count_below(NLs, Rel, Lo, Mid, Count)
    ).

arg_pos(term_position(_, _, _, _, Args), N, P) :- !,
    (   nth1(N, Args, P) -> true ; P = none ).
arg_pos(parentheses_term_position(_, _, Inner), N, P) :- !,
    arg_pos(Inner, N, P).
arg_pos(_, _, none).

elem_positions(list_position(_, _, Elems, _), Elems) :- !.
elem_positions(parentheses_term_position(_, _, Inner), Elems) :- !,
    elem_positions(Inner, Elems).
elem_positions(_, []).

%   nth element's position, or none
elem_pos(Elems, I, P) :-
    (   nth1(I, Elems, P) -> true ; P = none ).

                 /*******************************
                 *       CLAUSE-LEVEL CHECKS     *
                 *******************************/

%   Facts: a list of fact(Kind, Line, Data) for the global checks.

%   check_clauses(+Clauses, +In, +Ctx, -Facts, -Errors): each clause no
%   longer than max_located_chars is read again with its subterm
%   positions, so that each error names the line of the part it is about.
check_clauses([], _, _, [], []).
check_clauses([C0|Cs], In, Ctx, Facts, Errors) :-
    (   with_positions(C0, In, C) -> true ; C = C0 ),
    check_clause(C, Ctx, Facts, Facts1, Errors, Errors1),
    check_clauses(Cs, In, Ctx, Facts1, Errors1).

check_clause(clause(T, Line, _, _), ctx(File, _), Fs, Fs, [E|Es], Es) :-
    T = (:- Body), !,
    format(string(M), "directive refused: ~q (a mission file is data and is never executed)",
           [(:- Body)]),
    E = mission_error(File, Line, M).
check_clause(clause(T, Line, _, _), ctx(File, _), Fs, Fs, [E|Es], Es) :-
    T = (_ :- _), !,
    E = mission_error(File, Line,
                      "rule refused: a mission file holds facts only (mission/2, completion/1, initial/1, phase/4)").
check_clause(clause(T, Line, SP, Offs), Ctx, Fs0, Fs, Es0, Es) :-
    (   mission_clause(T)
    ->  Sub = sub(Line, SP, Offs),
        phrase(check_fact(T, Sub, Ctx, Fs0, Fs), Es0, Es)
    ;   Ctx = ctx(File, _),
        (   callable(T) -> functor(T, N, A), format(string(M0), "~q/~w", [N, A])
        ;   format(string(M0), "~q", [T])
        ),
        format(string(M), "unknown clause ~s: expected mission/2, completion/1, initial/1 or phase/4",
               [M0]),
        Es0 = [mission_error(File, Line, M)|Es],
        Fs = Fs0
    ).

mission_clause(mission(_, _)).
mission_clause(completion(_)).
mission_clause(initial(_)).
mission_clause(phase(_, _, _, _)).

%   err(+Sub, +Pos, +Ctx, +Format, +Args)// : one error at the line of Pos;
%   the terms of the file in Args are quoted at most 6 deep,
%   the message is cut at max_message_chars.
err(sub(Line, _, Offs), Pos, ctx(File, _), Fmt, Args) -->
    { pos_line(Pos, Offs, Line, L),
      maplist(shallow(6), Args, Args1),
      format(string(M0), Fmt, Args1),
      mission_parameter(max_message_chars, Max),
      (   string_length(M0, Len), Len > Max
      ->  sub_string(M0, 0, Max, _, M1), string_concat(M1, " ...", M)
      ;   M = M0
      ) },
    [ mission_error(File, L, M) ].

%   shallow(+Depth, +Term, -Shallow): Term with its subterms deeper than
%   Depth replaced by '...' (a term of the file can be nested very deep).
shallow(_, T, T) :-
    \+ compound(T), !.
shallow(0, _, '...') :- !.
shallow(D, T, S) :-
    D1 is D - 1,
    compound_name_arguments(T, N, As),
    maplist(shallow(D1), As, As1),
    compound_name_arguments(S, N, As1).

subpos(sub(_, SP, _), N, P) :- arg_pos(SP, N, P).

check_fact(mission(Name, Opts), Sub, Ctx, [fact(mission, Line, mission(Name, Opts))|Fs], Fs) -->
    { Sub = sub(Line, _, _), subpos(Sub, 1, NP), subpos(Sub, 2, OP) },
    (   { atom(Name) } -> [] ; err(Sub, NP, Ctx, "mission name must be an atom, found ~q", [Name]) ),
    check_option_list(Opts, OP, mission_option, "mission option", Sub, Ctx).
check_fact(completion(Opts), Sub, Ctx, [fact(completion, Line, Opts)|Fs], Fs) -->
    { Sub = sub(Line, _, _), subpos(Sub, 1, OP) },
    check_option_list(Opts, OP, completion_opt, "completion option", Sub, Ctx).
check_fact(initial(P), Sub, Ctx, [fact(initial, Line, P)|Fs], Fs) -->
    { Sub = sub(Line, _, _) },
    (   { atom(P) } -> [] ; err(Sub, none, Ctx, "initial phase must be an atom, found ~q", [P]) ).
check_fact(phase(Name, Cmd, Opts, Succs0), Sub, Ctx,
           [fact(phase, Line, phase(Name, Cmd, Opts, Succs, SuccLines))|Fs], Fs) -->
    { Sub = sub(Line, _, Offs),
      (   long_list(Succs0) -> Succs = too_long ; Succs = Succs0 ),   % refused below
      subpos(Sub, 1, NP), subpos(Sub, 2, CP), subpos(Sub, 3, OP), subpos(Sub, 4, SP)
    },
    (   { atom(Name) }
    ->  (   { terminal(Name) }
        ->  err(Sub, NP, Ctx, "~q is a terminal (success, failure) and cannot be a phase name", [Name])
        ;   []
        )
    ;   err(Sub, NP, Ctx, "phase name must be an atom, found ~q", [Name])
    ),
    check_command(Cmd, CP, Sub, Ctx),
    check_option_list(Opts, OP, phase_option(Cmd), "phase option", Sub, Ctx),
    check_successors(Succs0, SP, Name, Cmd, Opts, Sub, Ctx),
    { succ_lines(Succs, SP, Offs, Line, SuccLines) }.

%   long_list(+List): a proper list longer than max_list_length
long_list(List) :-
    is_list(List),
    mission_parameter(max_list_length, Max),
    length(List, N),
    N > Max.

%   too_long(+List, +Pos, +What, +Sub, +Ctx)// : the error for a long_list/1
too_long(List, Pos, What, Sub, Ctx) -->
    { length(List, N), mission_parameter(max_list_length, Max) },
    err(Sub, Pos, Ctx, "~s list has ~D elements, more than ~D", [What, N, Max]).

succ_lines(Succs, SP, Offs, Line, Lines) :-
    (   is_list(Succs)
    ->  elem_positions(SP, Elems),
        findall(L, ( nth1(I, Succs, _), elem_pos(Elems, I, P),
                     pos_line(P, Offs, Line, L) ), Lines)
    ;   Lines = []
    ).

%   Options: a proper list of Name(Value) terms known by Kind, no duplicates
check_option_list(Opts, Pos, Kind, What, Sub, Ctx) -->
    (   { long_list(Opts) }
    ->  too_long(Opts, Pos, What, Sub, Ctx)
    ;   { is_list(Opts) }
    ->  { elem_positions(Pos, Elems) },
        check_options(Opts, 1, Elems, Kind, What, [], Sub, Ctx)
    ;   err(Sub, Pos, Ctx, "~s list expected, found ~q", [What, Opts])
    ).

check_options([], _, _, _, _, _, _, _) --> [].
check_options([O|Os], I, Elems, Kind, What, Seen, Sub, Ctx) -->
    { elem_pos(Elems, I, P) },
    (   { compound(O), compound_name_arity(O, N, 1) }
    ->  (   { memberchk(N, Seen) }
        ->  err(Sub, P, Ctx, "duplicate ~s ~q", [What, N])
        ;   check_option(Kind, O, P, What, Sub, Ctx)
        ),
        { Seen1 = [N|Seen] }
    ;   err(Sub, P, Ctx, "unknown ~s ~q", [What, O]),
        { Seen1 = Seen }
    ),
    { I1 is I + 1 },
    check_options(Os, I1, Elems, Kind, What, Seen1, Sub, Ctx).

check_option(mission_option, budget(S), P, _, Sub, Ctx) --> !,
    positive(S, "budget (s)", P, Sub, Ctx).
check_option(mission_option, description(D), P, _, Sub, Ctx) --> !,
    (   { string(D) ; atom(D) } -> [] ; err(Sub, P, Ctx, "description must be text, found ~q", [D]) ).
check_option(completion_opt, O, P, What, Sub, Ctx) --> !,
    check_completion_option(O, P, What, Sub, Ctx).
check_option(phase_option(_), time_limit(S), P, _, Sub, Ctx) --> !,
    positive(S, "time_limit (s)", P, Sub, Ctx).
check_option(phase_option(Cmd), no_progress(S), P, _, Sub, Ctx) --> !,
    positive(S, "no_progress (s)", P, Sub, Ctx),
    (   { command_kind(Cmd, K), memberchk(K, [pose, station]) }
    ->  []
    ;   { command_kind(Cmd, K) }
    ->  err(Sub, P, Ctx, "no_progress applies to pose and station phases only, not to ~q", [K])
    ;   []
    ).
check_option(phase_option(_), completion(Opts), P, _, Sub, Ctx) --> !,
    check_option_list(Opts, P, completion_opt, "completion option", Sub, Ctx).
check_option(_, O, P, What, Sub, Ctx) -->
    { O =.. [N|_] },
    err(Sub, P, Ctx, "unknown ~s ~q", [What, N]).

check_completion_option(dwell(N), P, _, Sub, Ctx) --> !,
    (   { integer(N), N > 0 } -> []
    ;   err(Sub, P, Ctx, "dwell (consecutive fixes) must be a positive integer, found ~q", [N])
    ).
check_completion_option(sigma_psi(deg(D)), P, _, Sub, Ctx) --> !,
    positive(D, "sigma_psi (deg)", P, Sub, Ctx).
check_completion_option(O, P, What, Sub, Ctx) -->
    { O =.. [N, V] },
    (   { completion_option(N) }
    ->  { unit_of(N, U), format(string(Label), "~w (~w)", [N, U]) },
        positive(V, Label, P, Sub, Ctx)
    ;   err(Sub, P, Ctx, "unknown ~s ~q", [What, N])
    ).

unit_of(sigma_x, m).
unit_of(sigma_y, m).
unit_of(sigma_psi, rad).
unit_of(w_e, dimensionless).
unit_of(w_edot, dimensionless).

positive(V, Label, P, Sub, Ctx) -->
    (   { number(V), V > 0 } -> []
    ;   err(Sub, P, Ctx, "~s must be a positive number, found ~q", [Label, V])
    ).

number_or_deg(V, _, _, _, _) --> { number(V) }, !.
number_or_deg(deg(D), _, _, _, _) --> { number(D) }, !.
number_or_deg(V, Label, P, Sub, Ctx) -->
    err(Sub, P, Ctx, "~s must be a number (rad) or deg(Degrees), found ~q", [Label, V]).

check_command(Cmd, P, Sub, Ctx) -->
    (   { known_command(Cmd) }
    ->  check_command_args(Cmd, P, Sub, Ctx)
    ;   err(Sub, P, Ctx,
            "unknown command ~q: expected dive(DepthM), sweep, pose(X, Y, Psi), station(X, Y, Psi, DurationS), surface or wait(Seconds)",
            [Cmd])
    ).

known_command(dive(_)).
known_command(sweep).
known_command(pose(_, _, _)).
known_command(station(_, _, _, _)).
known_command(surface).
known_command(wait(_)).

check_command_args(dive(D), P, Sub, Ctx) --> !,
    { mission_parameter(max_depth_m, Max) },
    (   { number(D), D >= 0, D =< Max } -> []
    ;   err(Sub, P, Ctx, "dive depth must be a number in 0..~w m, found ~q", [Max, D])
    ).
check_command_args(pose(X, Y, Psi), P, Sub, Ctx) --> !,
    check_pose(X, Y, Psi, P, Sub, Ctx).
check_command_args(station(X, Y, Psi, S), P, Sub, Ctx) --> !,
    check_pose(X, Y, Psi, P, Sub, Ctx),
    positive(S, "station duration (s)", P, Sub, Ctx).
check_command_args(wait(S), P, Sub, Ctx) --> !,
    positive(S, "wait duration (s)", P, Sub, Ctx).
check_command_args(_, _, _, _) --> [].

check_pose(X, Y, Psi, P, Sub, Ctx) -->
    (   { number(X), number(Y), angle_rad(Psi, Rad) }
    ->  check_in_tank(X, Y, Rad, P, Sub, Ctx)
    ;   (   { number(X) } -> [] ; err(Sub, P, Ctx, "pose X must be a number (m), found ~q", [X]) ),
        (   { number(Y) } -> [] ; err(Sub, P, Ctx, "pose Y must be a number (m), found ~q", [Y]) ),
        number_or_deg(Psi, "pose heading", P, Sub, Ctx)
    ).

angle_rad(A, R) :- number(A), !, R is float(A).
angle_rad(deg(D), R) :- number(D), R is float(D)*pi/180.

check_in_tank(X, Y, Psi, P, Sub, Ctx) -->
    { Ctx = ctx(_, tank(X0, X1, Y0, Y1, S, _)),
      mission_parameter(wall_margin_m, Mg),
      Sx is X + S*cos(Psi), Sy is Y + S*sin(Psi),
      findall(What-Wall,
              ( member(What-(PX, PY), [ "centre of mass"-(X, Y),
                                        "sonar head"-(Sx, Sy) ]),
                too_close(PX, PY, X0, X1, Y0, Y1, Mg, Wall) ),
              Bad0),
      sort(Bad0, Bad)
    },
    (   { Bad == [] } -> []
    ;   { maplist([W-Wl, T]>>format(string(T), "its ~s is closer than ~w m to the wall ~w", [W, Mg, Wl]),
                  Bad, Texts),
          atomic_list_concat(Texts, '; ', Why),
          format(string(Head), "pose (~4f, ~4f, ~4f rad) is outside the tank", [X, Y, Psi])
        },
        err(Sub, P, Ctx, "~s: ~w", [Head, Why])
    ),
    check_keep_out(X, Y, Psi, P, Sub, Ctx).

%   the centre of mass and the sonar head outside the cylinder's keep-out
%   circle (radius + keep_out_margin_m, centred on the nav origin)
check_keep_out(X, Y, Psi, P, Sub, Ctx) -->
    { Ctx = ctx(_, tank(_, _, _, _, S, R)),
      mission_parameter(keep_out_margin_m, Mg),
      K is R + Mg,
      Sx is X + S*cos(Psi), Sy is Y + S*sin(Psi),
      findall(T, ( member(What-(PX, PY), [ "centre of mass"-(X, Y), "sonar head"-(Sx, Sy) ]),
                   D is sqrt(PX*PX + PY*PY), D < K,
                   format(string(T), "its ~s is ~4f m from the cylinder's centre", [What, D]) ),
              Texts)
    },
    (   { Texts == [] } -> []
    ;   { atomic_list_concat(Texts, '; ', Why) },
        err(Sub, P, Ctx,
            "pose (~4f, ~4f, ~4f rad) is inside the cylinder's keep-out circle (radius ~w m = cylinder ~w m + margin ~w m): ~w",
            [X, Y, Psi, K, R, Mg, Why])
    ).

% the same comparisons as sim/scenario.py pose_problem (tests/test_agreement.py)
too_close(PX, _, X0, _, _, _, Mg, W) :- PX < X0 + Mg, format(atom(W), 'X = ~w', [X0]).
too_close(PX, _, _, X1, _, _, Mg, W) :- PX > X1 - Mg, format(atom(W), 'X = ~w', [X1]).
too_close(_, PY, _, _, Y0, _, Mg, W) :- PY < Y0 + Mg, format(atom(W), 'Y = ~w', [Y0]).
too_close(_, PY, _, _, _, Y1, Mg, W) :- PY > Y1 - Mg, format(atom(W), 'Y = ~w', [Y1]).

check_successors(Succs, Pos, Name, Cmd, Opts, Sub, Ctx) -->
    (   { long_list(Succs) }
    ->  too_long(Succs, Pos, "successor", Sub, Ctx)
    ;   { is_list(Succs) }
    ->  { elem_positions(Pos, Elems) },
        check_succ_elems(Succs, 1, Elems, [], Sub, Ctx),
        (   { known_command(Cmd), is_list(Opts), \+ long_list(Opts) }
        ->  { command_outcomes(Cmd, Opts, Required, Possible),
              command_kind(Cmd, Kind),
              findall(O, member((O -> _), Succs), Routed)
            },
            missing_outcomes(Required, Routed, Name, Kind, Required, Sub, Ctx),
            impossible_outcomes(Succs, 1, Elems, Possible, Name, Kind, Opts, Sub, Ctx)
        ;   []
        )
    ;   err(Sub, Pos, Ctx, "successor list [Outcome -> Next, ...] expected, found ~q", [Succs])
    ).

check_succ_elems([], _, _, _, _, _) --> [].
check_succ_elems([S|Ss], I, Elems, Seen, Sub, Ctx) -->
    { elem_pos(Elems, I, P) },
    (   { S = (O -> N) }
    ->  (   { outcome(O) }
        ->  (   { memberchk(O, Seen) }
            ->  err(Sub, P, Ctx, "outcome ~q routed twice", [O])
            ;   []
            )
        ;   { atomic_list_concat([reached, target_found, target_lost, timeout, no_progress, fault, contact, abort], ', ', All) },
            err(Sub, P, Ctx, "unknown outcome ~q: expected one of ~w", [O, All])
        ),
        (   { atom(N) } -> []
        ;   err(Sub, P, Ctx, "successor of ~q must be a phase name or success/failure, found ~q", [O, N])
        ),
        { Seen1 = [O|Seen] }
    ;   err(Sub, P, Ctx, "successor must be Outcome -> Next, found ~q", [S]),
        { Seen1 = Seen }
    ),
    { I1 is I + 1 },
    check_succ_elems(Ss, I1, Elems, Seen1, Sub, Ctx).

missing_outcomes([], _, _, _, _, _, _) --> [].
missing_outcomes([O|Os], Routed, Name, Kind, Req, Sub, Ctx) -->
    (   { memberchk(O, Routed) } -> []
    ;   { atomic_list_concat(Req, ', ', ReqA) },
        err(Sub, none, Ctx,
            "phase ~q: outcome ~q has no successor (a ~q phase with these options must route ~w)",
            [Name, O, Kind, ReqA])
    ),
    missing_outcomes(Os, Routed, Name, Kind, Req, Sub, Ctx).

impossible_outcomes([], _, _, _, _, _, _, _, _) --> [].
impossible_outcomes([S|Ss], I, Elems, Possible, Name, Kind, Opts, Sub, Ctx) -->
    { elem_pos(Elems, I, P) },
    (   { S = (O -> _), outcome(O), \+ memberchk(O, Possible) }
    ->  { why_impossible(O, Kind, Why) },
        err(Sub, P, Ctx, "phase ~q: outcome ~q can never happen (~s)", [Name, O, Why])
    ;   []
    ),
    { I1 is I + 1 },
    impossible_outcomes(Ss, I1, Elems, Possible, Name, Kind, Opts, Sub, Ctx).

why_impossible(timeout, _, "the phase has no time_limit(S) option") :- !.
why_impossible(no_progress, _, "the phase has no no_progress(S) option") :- !.
why_impossible(O, Kind, Why) :-
    format(string(Why), "a ~q phase does not produce ~q", [Kind, O]).

                 /*******************************
                 *         GLOBAL CHECKS         *
                 *******************************/

global_checks(Facts, ctx(File, _), Errors) :-
    phrase(global(Facts, File), Errors).

global(Facts, File) -->
    single(mission, Facts, File, true),
    single(initial, Facts, File, true),
    single(completion, Facts, File, false),
    { findall(L-P, member(fact(phase, L, P), Facts), Phases0),
      sort(1, @=<, Phases0, Phases)
    },
    (   { Phases == [] }
    ->  { format(string(M), "no phase/4 facts", []) },
        [ mission_error(File, 1, M) ]
    ;   duplicate_phases(Phases, [], File),
        { findall(N, member(_-phase(N, _, _, _, _), Phases), Names) },
        unknown_successors(Phases, Names, File),
        initial_known(Facts, Names, File),
        graph_checks(Facts, Phases, Names, File)
    ).

single(Kind, Facts, File, Required) -->
    { findall(L, member(fact(Kind, L, _), Facts), Ls0), msort(Ls0, Ls) },
    (   { Ls == [], Required == true }
    ->  { kind_arity(Kind, KA),
          format(string(M), "missing ~w fact", [KA]) },
        [ mission_error(File, 1, M) ]
    ;   { Ls = [First, _|_] }
    ->  { Ls = [_|Dups], kind_arity(Kind, KA) },
        foldl(dup_single(File, KA, First), Dups)
    ;   []
    ).

kind_arity(mission, 'mission/2').
kind_arity(initial, 'initial/1').
kind_arity(completion, 'completion/1').

dup_single(File, KA, First, L) -->
    { format(string(M), "duplicate ~w fact (first at line ~w)", [KA, First]) },
    [ mission_error(File, L, M) ].

duplicate_phases([], _, _) --> [].
duplicate_phases([L-phase(N, _, _, _, _)|Ps], Seen, File) -->
    (   { atom(N), memberchk(N-L0, Seen) }
    ->  { format(string(M), "duplicate phase ~q (first defined at line ~w)", [N, L0]) },
        [ mission_error(File, L, M) ],
        duplicate_phases(Ps, Seen, File)
    ;   duplicate_phases(Ps, [N-L|Seen], File)
    ).

unknown_successors([], _, _) --> [].
unknown_successors([L-phase(N, _, _, Succs, SLs)|Ps], Names, File) -->
    (   { is_list(Succs) }
    ->  foldl(unknown_succ(File, L, N, Names), Succs, SLs)
    ;   []
    ),
    unknown_successors(Ps, Names, File).

unknown_succ(File, L0, N, Names, S, SL) -->
    (   { S = (O -> Next), atom(Next), \+ terminal(Next), \+ memberchk(Next, Names) }
    ->  { ( integer(SL) -> L = SL ; L = L0 ),
          format(string(M), "phase ~q: outcome ~q leads to unknown phase ~q (not a phase, success or failure)",
                 [N, O, Next]) },
        [ mission_error(File, L, M) ]
    ;   []
    ).

initial_known(Facts, Names, File) -->
    (   { member(fact(initial, L, P), Facts), atom(P), \+ memberchk(P, Names) }
    ->  { format(string(M), "initial phase ~q is not a phase", [P]) },
        [ mission_error(File, L, M) ]
    ;   []
    ).

graph_checks(Facts, Phases, Names, File) -->
    { findall(N-Next, ( member(_-phase(N, _, _, Succs, _), Phases), atom(N),
                        is_list(Succs), member((_ -> Next), Succs), atom(Next) ),
              Edges0),
      sort(Edges0, Edges),
      append(Names, [success, failure], Vs0),
      include(atom, Vs0, Vs1), sort(Vs1, Vs),
      vertices_edges_to_ugraph(Vs, Edges, G)
    },
    (   { member(fact(initial, _, Init), Facts), atom(Init), memberchk(Init, Names) }
    ->  { reachable(Init, G, Reach) },
        foldl(unreachable(File, Reach, Init), Phases)
    ;   []
    ),
    { transpose_ugraph(G, GT),
      findall(R, ( terminal(T), reachable(T, GT, R) ), Rs),
      append(Rs, CanEnd0), sort(CanEnd0, CanEnd),
      findall(N, ( member(N, Names), atom(N), \+ memberchk(N, CanEnd) ), Stuck0),
      sort(Stuck0, Stuck)
    },
    foldl(stuck(File, Stuck), Phases).

unreachable(File, Reach, Init, L-phase(N, _, _, _, _)) -->
    (   { atom(N), \+ memberchk(N, Reach) }
    ->  { format(string(M), "phase ~q is unreachable from the initial phase ~q", [N, Init]) },
        [ mission_error(File, L, M) ]
    ;   []
    ).

stuck(File, Stuck, L-phase(N, _, _, _, _)) -->
    (   { memberchk(N, Stuck) }
    ->  { atomic_list_concat(Stuck, ', ', SA),
          format(string(M), "phase ~q can never end the mission: no path to success or failure (cycle with no exit among ~w)",
                 [N, SA]) },
        [ mission_error(File, L, M) ]
    ;   []
    ).

                 /*******************************
                 *            BUILD              *
                 *******************************/

build_mission(File, Facts, Mission) :-
    memberchk(fact(mission, _, mission(Name, MOpts)), Facts),
    memberchk(fact(initial, _, Init), Facts),
    completion_defaults(C0),
    (   memberchk(fact(completion, _, COpts), Facts)
    ->  completion_override(COpts, C0, C)
    ;   C = C0
    ),
    (   memberchk(budget(B0), MOpts) -> B is float(B0) ; B = none ),
    (   memberchk(description(D0), MOpts) -> atom_string(D0, D) ; D = "" ),
    mission_defaults(Defaults),
    SurfS is float(Defaults.surface_time_limit_s),
    findall(L-P, member(fact(phase, L, P), Facts), Ps0),
    sort(1, @=<, Ps0, Ps),
    maplist(build_phase(C), Ps, Phases),
    Mission = mission{name: Name, file: File, description: D, budget: B,
                      completion: C, initial: Init, phases: Phases,
                      surface_time_limit: SurfS}.

build_phase(C0, L-phase(N, Cmd0, Opts0, Succs0, _),
            phase{name: N, command: Cmd, options: Opts, successors: Succs,
                  completion: C, line: L}) :-
    norm_command(Cmd0, Cmd),
    (   memberchk(completion(COpts), Opts0)
    ->  completion_override(COpts, C0, C)
    ;   C = C0
    ),
    findall(O, ( member(O0, Opts0), norm_option(O0, O) ), Opts),
    findall(O-S, member((O -> S), Succs0), Succs).

norm_command(dive(D), dive(F)) :- F is float(D).
norm_command(sweep, sweep).
norm_command(pose(X, Y, P), pose(Xf, Yf, R)) :-
    Xf is float(X), Yf is float(Y), angle_rad(P, R).
norm_command(station(X, Y, P, S), station(Xf, Yf, R, Sf)) :-
    Xf is float(X), Yf is float(Y), angle_rad(P, R), Sf is float(S).
norm_command(surface, surface).
norm_command(wait(S), wait(F)) :- F is float(S).

norm_option(time_limit(S), time_limit(F)) :- F is float(S).
norm_option(no_progress(S), no_progress(F)) :- F is float(S).

                 /*******************************
                 *           MESSAGES            *
                 *******************************/

%!  mission_error_text(+Error, -Text:string) is det.
%
%   Text is Error = mission_error(File, Line, Message) as "File:Line: Message".

mission_error_text(mission_error(File, Line, Msg), Text) :-
    format(string(Text), "~w:~w: ~w", [File, Line, Msg]).

%!  print_mission_errors(+Stream, +Errors:list) is det.
%
%   Print every mission error on its own line of Stream as File:Line: Message.

print_mission_errors(Stream, Errors) :-
    forall(member(E, Errors),
           ( mission_error_text(E, T), format(Stream, "~s~n", [T]) )).

:- multifile prolog:error_message//1.

prolog:error_message(mission_invalid(File, Errors)) -->
    { length(Errors, N) },
    [ 'mission ~w refused (~d error(s)):'-[File, N] ],
    mission_error_lines(Errors).

mission_error_lines([]) --> [].
mission_error_lines([E|Es]) -->
    { mission_error_text(E, T) },
    [ nl, '    ~s'-[T] ],
    mission_error_lines(Es).
