% Poses against the cylinder's keep-out circle (radius 0.25 m + margin
% 0.25 m = 0.5 m about the nav origin; sonar head 0.5 m ahead).
mission(keep_out, []).
initial(p1).
phase(p1, pose(0.05, 0.0, 0.0), [],
      [reached -> p2, target_lost -> failure, fault -> failure]).
phase(p2, pose(-0.8, 0.0, 0.0), [],
      [reached -> p3, target_lost -> failure, fault -> failure]).
phase(p3, station(1.2, 0.0, deg(180), 10), [],
      [reached -> p4, target_lost -> failure, fault -> failure]).
phase(p4, pose(0.0, 0.9, deg(-90)), [],
      [reached -> success, target_lost -> failure, fault -> failure]).
