mission(missing_outcome, []).
initial(p).
phase(p, pose(1.5, 0.0, 0.0), [time_limit(100)],
      [reached -> s, fault -> failure]).
phase(s, sweep, [], [target_found -> success, reached -> failure, fault -> failure]).
