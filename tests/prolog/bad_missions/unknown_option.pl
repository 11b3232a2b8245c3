mission(unknown_option, [budget(100), speed(3)]).
initial(a).
phase(a, surface,
      [time_limit(10), colour(red)],
      [reached -> success, timeout -> failure, fault -> failure]).
completion([sigma_x(0.1), gain(2)]).
