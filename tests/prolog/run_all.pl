/*  Run every plunit suite in tests/prolog/test_*.pl.

    swipl -q tests/prolog/run_all.pl

    Loads every file matching test_*.pl in this directory (the strategic
    level adds its own), runs all tests and halts with status 0 if every
    test passed and every file loaded without error, 1 otherwise.
    (SWI-Prolog 9.0.4: run_tests/0 is semidet and fails if a test failed.)
*/

:- use_module(library(plunit)).
:- use_module(library(lists)).

:- dynamic load_errors/1.
load_errors(0).

:- multifile user:message_hook/3.
user:message_hook(_, error, _) :-
    retract(load_errors(N)),
    N1 is N + 1,
    assertz(load_errors(N1)),
    fail.

:- prolog_load_context(directory, Dir),
   asserta(test_dir(Dir)).

:- initialization(main, main).

main :-
    test_dir(Dir),
    directory_file_path(Dir, 'test_*.pl', Pattern),
    expand_file_name(Pattern, Files0),
    msort(Files0, Files),
    forall(member(F, Files),
           catch(load_files(F, [if(not_loaded)]), E,
                 ( print_message(error, E) ))),
    load_errors(LoadErrors),
    (   LoadErrors =:= 0
    ->  true
    ;   format(user_error, "run_all: ~d error(s) while loading tests~n",
               [LoadErrors]),
        halt(1)
    ),
    (   run_tests
    ->  halt(0)
    ;   halt(1)
    ).
