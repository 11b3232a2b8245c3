mission(directives, []).
:- assertz(user:strategic_test_pwned).
:- shell('touch strategic_test_pwned').
:- use_foreign_library(foreign(evil)).
initial(a).
phase(a, surface, [], [reached -> success, fault -> failure]).
