% Station keeping: dive to 0.4 m, find the cylinder, go to a pose in front
% of it (held until eq 27 says reached), then keep station on that pose for
% 120 s of simulated time (outcome reached after the duration), and
% surface.  Losing the target while on station sends the vehicle to a
% timed re-search that returns to the approach.

mission(station_keep, [budget(900),
                       description("Reach a pose by eq 27, then keep station on it for 120 s")]).

initial(dive).

phase(dive,     dive(0.4), [time_limit(60)],
      [reached -> search, timeout -> abort, fault -> abort]).
phase(search,   sweep,     [time_limit(120)],
      [target_found -> approach, timeout -> abort, fault -> abort]).
phase(approach, pose(2.13, -2.13, 0.0), [time_limit(300), no_progress(120)],
      [reached -> station, target_lost -> research, timeout -> abort,
       no_progress -> abort, fault -> abort]).
% Looser heading threshold on station (5 deg), same positions.
phase(station,  station(2.13, -2.13, 0.0, 120), [time_limit(180), completion([sigma_psi(deg(5))])],
      [reached -> finish, target_lost -> research, timeout -> abort, fault -> abort]).
phase(research, sweep,     [time_limit(60)],
      [target_found -> approach, timeout -> abort, fault -> abort]).
phase(finish,   surface,   [time_limit(60)],
      [reached -> success, timeout -> failure, fault -> failure]).
phase(abort,    surface,   [time_limit(60)],
      [reached -> failure, timeout -> failure, fault -> failure]).
