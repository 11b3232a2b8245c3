mission(depth, []).
initial(a).
phase(a, dive(2.5), [], [reached -> b, fault -> failure]).
phase(b, dive(-0.1), [], [reached -> success, fault -> failure]).
