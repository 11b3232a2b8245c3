/*  The strategic level and bridge/schema.json agree: the event kinds the
    executive knows are the schema's; every directive it can send passes
    the schema's check; every field it reads from an event is one the
    schema declares.  The executive keeps its own list of event kinds
    (executive:event_kind/1, so that its pure core needs no schema); this
    is the test that keeps the copy right.
*/
:- module(test_strategic_schema, []).
:- use_module(library(plunit)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(prolog_source)).
:- use_module('../../strategic/search_paths').
:- use_module(phoenix(strategic/mission)).
:- use_module(phoenix(strategic/executive)).
:- use_module(phoenix(bridge/prolog/schema)).

schema_enum(Type, Field, Values) :-
    schema_fields(Type, Fields),
    memberchk(Field-enum(Values0), Fields),
    msort(Values0, Values).

%   source_terms(+Alias, -Terms): the clauses of a source file, as terms
source_terms(Spec, Terms) :-
    absolute_file_name(Spec, File, [file_type(prolog), access(read)]),
    setup_call_cleanup(
        prolog_open_source(File, In),
        findall(T, ( repeat,
                     prolog_read_source_term(In, T, _, []),
                     ( T == end_of_file -> !, fail ; true ) ),
                Terms),
        prolog_close_source(In)).

%   called_with(+Terms, +Name/Arity, +ArgN, -Atoms): the atoms at argument
%   ArgN of every call of Name/Arity in Terms
called_with(Terms, Name/Arity, ArgN, Atoms) :-
    findall(A, ( member(T, Terms), sub_term(G, T), compound(G),
                 compound_name_arity(G, Name, Arity), arg(ArgN, G, A), atom(A) ),
            As),
    sort(As, Atoms).

:- begin_tests(strategic_schema).

test(event_kinds_are_the_schemas) :-
    findall(K, event_kind(K), Ks0), msort(Ks0, Ks),
    schema_enum(event, kind, Schema),
    assertion(Ks == Schema).

test(every_directive_the_executive_sends_passes_the_schema) :-
    source_terms(phoenix(strategic/executive), Terms),
    called_with(Terms, directive/3, 2, Actions),
    assertion(Actions \== []),
    schema_enum(directive, action, Schema),
    assertion(subtract(Actions, Schema, [])),
    mission_file(five_pose, F), validate_mission(F, M),
    executive_init(M, S),
    forall(member(A, Actions),
           ( executive:directive(S, A, D),
             assertion(catch(schema_check(D.put(seq, 1)), E, (print_message(error, E), fail))) )).

test(every_event_field_the_strategic_level_reads_is_declared) :-
    source_terms(phoenix(strategic/executive), T1),
    source_terms(phoenix(strategic/completion), T2),
    called_with(T1, event_field/3, 2, Read1),
    called_with(T2, fix_number/3, 2, Read2),
    append(Read1, Read2, Read0), sort(Read0, Read),
    assertion(Read \== []),
    schema_fields(event, Fields),
    findall(N, member(N-_, Fields), Declared),
    assertion(subtract(Read, Declared, [])).

:- end_tests(strategic_schema).
