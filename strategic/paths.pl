/*  Outcome paths of a mission, the way the NPS Mission Execution
    Automaton enumerates its success and failure paths: every simple path
    (no phase twice) from the initial phase to a terminal, following the
    routed outcomes.  Each path is a scenario for a regression run that
    forces those outcomes phase by phase.
*/

:- module(paths,
          [ mission_paths/2,            % +Mission, -Paths
            paths_json/3,               % +Mission, +Paths, -JSON
            print_paths_json/2          % +Stream, +Mission
          ]).
:- use_module(library(error)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(http/json)).
:- use_module(mission).

/** <module> Outcome paths

A path is a list of Phase-Outcome pairs followed by its terminal atom,
e.g. [dive-reached, search-target_found, ..., finish-reached, success].
Only routed outcomes are followed; an unrouted `abort` (which the
executive sends to the failure safe state) is not listed.
*/

%!  mission_paths(+Mission:dict, -Paths:list) is det.
%
%   Paths is every simple path from Mission's initial phase to success or
%   failure, in the order of the phases' successor lists (depth first).

mission_paths(Mission, Paths) :-
    must_be(dict, Mission),
    findall(P, path_from(Mission, Mission.initial, [], P), Paths).

path_from(M, Phase, Visited, [Phase-Outcome|Rest]) :-
    mission_phase(M, Phase, Ph),
    member(Outcome-Next, Ph.successors),
    (   terminal(Next)
    ->  Rest = [Next]
    ;   \+ memberchk(Next, [Phase|Visited]),
        path_from(M, Next, [Phase|Visited], Rest)
    ).

%!  paths_json(+Mission, +Paths, -JSON:dict) is det.
%
%   JSON is {"mission": Name, "count": N, "paths": [{"terminal": T,
%   "steps": [{"phase": P, "outcome": O}, ...]}, ...]}.

paths_json(Mission, Paths, _{mission: Mission.name, count: N, paths: Js}) :-
    length(Paths, N),
    maplist(path_json, Paths, Js).

path_json(Path, _{terminal: T, steps: Steps}) :-
    append(Pairs, [T], Path),
    maplist([P-O, _{phase: P, outcome: O}]>>true, Pairs, Steps).

%!  print_paths_json(+Stream, +Mission) is det.
%
%   Print the outcome paths of Mission as one JSON document on Stream.

print_paths_json(Stream, Mission) :-
    mission_paths(Mission, Paths),
    paths_json(Mission, Paths, J),
    json_write_dict(Stream, J, [width(72)]),
    nl(Stream).
