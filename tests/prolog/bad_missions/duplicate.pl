mission(duplicate, []).
initial(a).
phase(a, surface, [], [reached -> success, fault -> failure]).
phase(a, wait(3), [], [reached -> success, fault -> failure]).
