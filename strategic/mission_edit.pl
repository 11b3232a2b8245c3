/*  Edit the options of a mission's phases, on terms: the regression and
    outcome-path runs force a phase's outcome with a copy of the mission in
    which that phase's time_limit or no_progress is tiny.

        swipl strategic/mission_edit.pl --mission IN --out OUT \
              --set PHASE.OPTION=SECONDS [--set ...]

    The mission is read term by term (read_term/3, never consulted or
    called), the options of the named phases are replaced or added, and the
    clauses are written to OUT (comments and layout are not kept).  OUT is
    then validated like any mission file.  Exit status 0, or 2 with the
    reason on standard error (a phase that does not exist, a value that is
    not a number, a file that cannot be read).
*/

:- module(mission_edit,
          [ edit_phase_options/3,       % +Clauses0, +Edits, -Clauses
            edit_mission_file/3         % +In, +Edits, +Out
          ]).
:- use_module(library(error)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(main), [argv_options/4]).

:- initialization(main, main).

/** <module> Phase option edits on mission terms

Edits is a list of Phase-Option-Value (Phase and Option atoms, Value a
number): phase(Phase, _, Opts, _) gets Option(Value) in place of its
Option(_), or at the end of Opts when it has none.
*/

%!  edit_phase_options(+Clauses0:list, +Edits:list, -Clauses:list) is det.
%
%   Clauses is Clauses0 with Edits applied.  Raises
%   existence_error(phase, Phase) for an edit of a phase that Clauses0
%   does not define, type_error(number, V) for a value that is not one.

edit_phase_options(Clauses0, Edits, Clauses) :-
    must_be(list, Clauses0),
    must_be(list, Edits),
    forall(member(P-_-V, Edits),
           ( must_be(atom, P), must_be(number, V),
             (   memberchk(phase(P, _, _, _), Clauses0)
             ->  true
             ;   existence_error(phase, P)
             ) )),
    maplist(edit_clause(Edits), Clauses0, Clauses).

edit_clause(Edits, phase(P, C, Opts0, S), phase(P, C, Opts, S)) :-
    is_list(Opts0), !,
    findall(O-V, member(P-O-V, Edits), Mine),
    foldl(set_option, Mine, Opts0, Opts).
edit_clause(_, Clause, Clause).

set_option(Name-Value, Opts0, Opts) :-
    V is float(Value),
    New =.. [Name, V],
    (   nth0(I, Opts0, Old), compound(Old), compound_name_arity(Old, Name, 1)
    ->  nth0(I, Opts0, _, Rest), nth0(I, Opts, New, Rest)
    ;   append(Opts0, [New], Opts)
    ).

%!  edit_mission_file(+In, +Edits, +Out) is det.
%
%   Read the clauses of the mission file In, apply Edits
%   (edit_phase_options/3) and write them to Out.  Raises the errors of
%   edit_phase_options/3 and syntax errors of In.

edit_mission_file(In, Edits, Out) :-
    setup_call_cleanup(open(In, read, S, [encoding(utf8)]),
                       read_clauses(S, Clauses0),
                       close(S)),
    edit_phase_options(Clauses0, Edits, Clauses),
    setup_call_cleanup(open(Out, write, O, [encoding(utf8)]),
                       ( format(O, "% ~w with phase options edited (strategic/mission_edit.pl)~n", [In]),
                         forall(member(C, Clauses), portray_clause(O, C)) ),
                       close(O)).

read_clauses(S, Clauses) :-
    read_term(S, T, [syntax_errors(error)]),
    (   T == end_of_file
    ->  Clauses = []
    ;   Clauses = [T|Cs],
        read_clauses(S, Cs)
    ).

                 /*******************************
                 *        COMMAND LINE          *
                 *******************************/

opt_type(mission, mission, file).
opt_type(out,     out,     file).
opt_type(set,     set,     string).
opt_meta(set, 'PHASE.OPTION=SECONDS').

opt_help(mission, "mission file to edit").
opt_help(out,     "file to write the edited mission to").
opt_help(set,     "replace or add an option of a phase, e.g. search.time_limit=2.0 (repeatable)").

main :-
    current_prolog_flag(argv, Argv),
    argv_options(Argv, _, Opts, [on_error(halt(2))]),
    catch(main(Opts), E,
          ( message_to_codes_(E, Msg),
            format(user_error, "mission_edit: ~s~n", [Msg]),
            halt(2) )).

main(Opts) :-
    (   memberchk(mission(In), Opts), memberchk(out(Out), Opts)
    ->  true
    ;   throw(error(usage("--mission IN and --out OUT are required"), _))
    ),
    findall(E, ( member(set(S), Opts), set_edit(S, E) ), Edits),
    edit_mission_file(In, Edits, Out).

set_edit(S, P-O-V) :-
    (   split_string(S, "=", " ", [Key, VS]),
        split_string(Key, ".", " ", [PS, OS]), PS \== "", OS \== "",
        number_string(V, VS)
    ->  atom_string(P, PS), atom_string(O, OS)
    ;   throw(error(usage("--set ~w: expected PHASE.OPTION=NUMBER"-[S]), _))
    ).

message_to_codes_(error(usage(Fmt-Args), _), Msg) :- !,
    format(string(Msg), Fmt, Args).
message_to_codes_(error(usage(Msg), _), Msg) :- !.
message_to_codes_(error(existence_error(phase, P), _), Msg) :- !,
    format(string(Msg), "mission has no phase ~q", [P]).
message_to_codes_(E, Msg) :-
    use_module(error_text),
    error_text:error_text(E, Msg).
