mission(unreachable, []).
initial(a).
phase(a, surface, [], [reached -> success, fault -> failure]).
phase(island, wait(5), [], [reached -> a, fault -> failure]).
