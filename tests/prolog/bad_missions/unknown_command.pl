mission(unknown_command, []).
initial(a).
phase(a, fly(3), [],
      [reached -> b, fault -> failure]).
phase(b, surface, [], [reached -> success, fault -> failure]).
