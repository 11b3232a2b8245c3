/*  Benchmark of the mission validator on large files (not a test):

        swipl strategic/bench_validate.pl

    Makes four files of about 10 MB in a temporary folder - five_pose
    after 265 000 comment lines, a term nested 200 000 deep, one phase with
    800 000 distinct options, 150 000 phase facts - and prints, for each,
    the validator's CPU and wall time (mission_check/4, SWI-Prolog started
    and the file written excluded) and its first error.
*/

:- use_module(library(readutil)).
:- use_module(search_paths).
:- use_module(mission).

:- initialization(main, main).

main :-
    project_root(Root),
    directory_file_path(Root, 'missions/five_pose.pl', Five),
    read_file_to_string(Five, FiveText, []),
    forall(case(Name, FiveText, Writer),
           bench(Name, Writer)).

case(comments_10mb, Five, [S]>>( forall(between(1, 265000, I),
                                         format(S, "% comment line ~d padding padding~n", [I])),
                                  write(S, Five) )).
case(nested_200k, _, [S]>>( format(S, "mission(deep, []).~ninitial(p1).~nphase(p1, ", []),
                             forall(between(1, 200000, _), write(S, 'f(')), write(S, x),
                             forall(between(1, 200000, _), write(S, ')')),
                             format(S, ", [], [reached -> success]).~n", []) )).
case(options_800k, _, [S]>>( format(S, "mission(big, []).~ninitial(p1).~nphase(p1, wait(1), [", []),
                              forall(between(1, 800000, I), format(S, "o~d(1), ", [I])),
                              format(S, "o(1)], [reached -> success, fault -> failure]).~n", []) )).
case(phases_150k, _, [S]>>( format(S, "mission(many, []).~ninitial(p0).~n", []),
                             forall(between(0, 150000, I),
                                    ( I1 is I + 1,
                                      format(S, "phase(p~d, wait(1), [], [reached -> p~d, fault -> failure]).~n",
                                             [I, I1]) )) )).

bench(Name, Writer) :-
    tmp_file_stream(text, File, S),
    call_cleanup(call(Writer, S), close(S)),
    size_file(File, Bytes),
    default_tank(Tank),
    garbage_collect,
    statistics(cputime, C0), get_time(W0),
    mission_check(File, Tank, _, Errors),
    statistics(cputime, C1), get_time(W1),
    delete_file(File),
    C is C1 - C0, W is W1 - W0,
    length(Errors, N),
    (   Errors = [mission_error(_, L, M)|_]
    ->  sub_atom(M, 0, _, _, _), ( string_length(M, ML), ML > 70 -> sub_string(M, 0, 70, _, M1) ; M1 = M ),
        format(string(First), "line ~w: ~s", [L, M1])
    ;   First = "valid"
    ),
    format("~w: ~D bytes, ~3f s CPU, ~3f s wall, ~d error(s); ~s~n", [Name, Bytes, C, W, N, First]).
