mission(cycle, []).
initial(a).
phase(a, wait(5), [], [reached -> b, fault -> failure]).
phase(b, wait(5), [], [reached -> c, fault -> c]).
phase(c, wait(5), [], [reached -> b, fault -> b]).
