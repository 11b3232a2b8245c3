% A mission that lasts (3000 s of station keeping, about 30 000 lockstep
% ticks): the fault tests inject their fault into a run that cannot end
% before the fault lands.  A five_pose run on the in-process engine lasts
% about a tenth of a second of wall time after its first 300 ticks, less
% than a busy machine may take to schedule the test that waits for them.
mission(long_station, [budget(4000),
                       description("Reach a pose, then keep station on it for 3000 s")]).
initial(dive).
phase(dive,     dive(0.4), [time_limit(60)],
      [reached -> search, timeout -> abort, fault -> abort]).
phase(search,   sweep,     [time_limit(120)],
      [target_found -> approach, timeout -> abort, fault -> abort]).
phase(approach, pose(2.13, -2.13, 0.0), [time_limit(300), no_progress(120)],
      [reached -> station, target_lost -> abort, timeout -> abort,
       no_progress -> abort, fault -> abort]).
phase(station,  station(2.13, -2.13, 0.0, 3000), [time_limit(3100)],
      [reached -> finish, target_lost -> abort, timeout -> abort, fault -> abort]).
phase(finish,   surface,   [time_limit(60)],
      [reached -> success, timeout -> failure, fault -> failure]).
phase(abort,    surface,   [time_limit(60)],
      [reached -> failure, timeout -> failure, fault -> failure]).
