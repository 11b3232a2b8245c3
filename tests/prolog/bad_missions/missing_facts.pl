% neither mission/2 nor initial/1
phase(a, surface, [], [reached -> success, fault -> failure]).
