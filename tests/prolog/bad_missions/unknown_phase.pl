mission(unknown_phase, []).
initial(a).
phase(a, surface, [],
      [reached -> success,
       fault -> nowhere]).
