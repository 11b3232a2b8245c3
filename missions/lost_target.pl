% Lost target: meant for a scenario in which the sonar fails (e.g.
% SCENARIO=sonar_fail).  The vehicle dives, finds the cylinder, heads for
% pose 1 of Table 1; when the target is lost it re-sweeps for at most 45 s
% (the recovery); if the cylinder is not found again the mission takes its
% abort path: surface, then the failure safe state (every thruster off).
% Expected outcome with a failed sonar: failure, cause pose1:target_lost.

mission(lost_target, [budget(600),
                      description("Recovery after a lost target, then abort to the safe state")]).

initial(dive).

phase(dive,    dive(0.4), [time_limit(60)],
      [reached -> search, timeout -> abort, fault -> abort]).
phase(search,  sweep,     [time_limit(120)],
      [target_found -> pose1, timeout -> abort, fault -> abort]).
phase(pose1,   pose(2.13, -2.13, 0.0), [time_limit(300), no_progress(120)],
      [reached -> finish, target_lost -> recover, timeout -> abort,
       no_progress -> abort, fault -> abort]).
phase(recover, sweep,     [time_limit(45)],
      [target_found -> pose1, timeout -> abort, fault -> abort]).
phase(finish,  surface,   [time_limit(60)],
      [reached -> success, timeout -> failure, fault -> failure]).
phase(abort,   surface,   [time_limit(60)],
      [reached -> failure, timeout -> failure, fault -> failure]).
