mission(unknown_clause, []).
initial(a).
helper(x).
phase(a, surface, [], [reached -> success, fault -> failure]) :- true.
phase(b, surface, [], [reached -> success, fault -> Next]).
