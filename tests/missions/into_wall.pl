% Drives into the east wall on purpose (tests/test_outcomes.py): the pose puts
% the sonar head 6 cm inside the wall's bumper (X = 2.96 - 0.05), and the
% set-point step overshoots in X by more than that, so the head touches the
% east wall.  The contact is routed to a pose 0.9 m back from the wall.

mission(into_wall, [budget(600), description("a pose against the east wall; the contact routed back")]).

initial(dive).

phase(dive,   dive(0.4), [time_limit(60)],
      [reached -> search, timeout -> abort, fault -> abort]).
phase(search, sweep,     [time_limit(120)],
      [target_found -> wall, timeout -> abort, fault -> abort]).
phase(wall,   pose(2.40, -2.13, 0.0), [time_limit(200)],
      [reached -> back, target_lost -> abort, timeout -> abort, fault -> abort, contact -> back]).
phase(back,   pose(1.5, -2.13, 0.0),  [time_limit(200)],
      [reached -> finish, target_lost -> abort, timeout -> abort, fault -> abort]).
phase(finish, surface,   [time_limit(60)],
      [reached -> success, timeout -> failure, fault -> failure]).
phase(abort,  surface,   [time_limit(60)],
      [reached -> failure, timeout -> failure, fault -> failure]).
