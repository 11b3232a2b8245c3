mission(outside_tank, []).
initial(p1).
phase(p1, pose(2.9, 0.0, 0.0), [],
      [reached -> p2, target_lost -> failure, fault -> failure]).
phase(p2, pose(0.0, 2.99, deg(180)), [],
      [reached -> p3, target_lost -> failure, fault -> failure]).
phase(p3, station(-2.5, 0.0, 3.1416, 10), [],
      [reached -> p4, target_lost -> failure, fault -> failure]).
phase(p4, pose(2.13, -2.13, 0.0), [],
      [reached -> success, target_lost -> failure, fault -> failure]).
