mission(syntax, []).
initial(a).
phase(a, surface, [], [reached -> success, fault -> failure).
phase(b, surface, [], [reached -> success fault -> failure]).
