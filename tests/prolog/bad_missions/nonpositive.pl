mission(nonpositive, [budget(abc)]).
completion([sigma_x(-1), dwell(0)]).
initial(a).
phase(a, wait(0), [time_limit(0)],
      [reached -> b, timeout -> failure, fault -> failure]).
phase(b, pose(1.5, 0.0, 0.0), [no_progress(-5), completion([w_edot(0)])],
      [reached -> success, target_lost -> failure, no_progress -> failure, fault -> failure]).
