% The paper's five-pose experiment (Marco & Healey, AUV '96, section 7,
% Table 1): dive to 0.4 m, sweep the sonar clockwise until the cylinder is
% identified, then hold the five poses of Table 1 in order, each until
% eq 27 says reached, and surface.  Poses are 2-5 m apart and the sway
% speed is slow (at most about 0.16 m/s), so each pose gets 300 s.
% A lost target sends the vehicle to a re-search phase (a sweep with a
% time limit) that returns to the same pose when the cylinder is found
% again; otherwise the mission aborts to the surface.

mission(five_pose, [budget(2400),
                    description("Marco & Healey 1996, section 7: five poses of Table 1")]).

% Eq 27 thresholds of section 7 (also the defaults of
% config/mission_defaults.json): sigma_oX = sigma_oY = 0.08 m,
% sigma_opsi = 0.1 rad, w_e = w_edot = 1, one fix.
completion([sigma_x(0.08), sigma_y(0.08), sigma_psi(0.1),
            w_e(1.0), w_edot(1.0), dwell(1)]).

initial(dive).

phase(dive,   dive(0.4), [time_limit(60)],
      [reached -> search, timeout -> abort, fault -> abort]).
phase(search, sweep,     [time_limit(120)],
      [target_found -> pose1, timeout -> abort, fault -> abort]).

% Table 1, pose 1 .. pose 5 (X m, Y m, psi rad)
phase(pose1, pose(2.13, -2.13, 0.0),    [time_limit(300), no_progress(120)],
      [reached -> pose2, target_lost -> search1, timeout -> abort,
       no_progress -> abort, fault -> abort]).
phase(pose2, pose(2.13, 0.0, 0.0),      [time_limit(300), no_progress(120)],
      [reached -> pose3, target_lost -> search2, timeout -> abort,
       no_progress -> abort, fault -> abort]).
phase(pose3, pose(2.13, 2.13, 0.0),     [time_limit(300), no_progress(120)],
      [reached -> pose4, target_lost -> search3, timeout -> abort,
       no_progress -> abort, fault -> abort]).
phase(pose4, pose(2.13, 0.0, 0.5236),   [time_limit(300), no_progress(120)],
      [reached -> pose5, target_lost -> search4, timeout -> abort,
       no_progress -> abort, fault -> abort]).
phase(pose5, pose(-2.74, -2.13, 0.0),   [time_limit(300), no_progress(120)],
      [reached -> finish, target_lost -> search5, timeout -> abort,
       no_progress -> abort, fault -> abort]).

% Re-search after a lost target: sweep again, back to the same pose.
phase(search1, sweep, [time_limit(60)],
      [target_found -> pose1, timeout -> abort, fault -> abort]).
phase(search2, sweep, [time_limit(60)],
      [target_found -> pose2, timeout -> abort, fault -> abort]).
phase(search3, sweep, [time_limit(60)],
      [target_found -> pose3, timeout -> abort, fault -> abort]).
phase(search4, sweep, [time_limit(60)],
      [target_found -> pose4, timeout -> abort, fault -> abort]).
phase(search5, sweep, [time_limit(60)],
      [target_found -> pose5, timeout -> abort, fault -> abort]).

phase(finish, surface, [time_limit(60)],
      [reached -> success, timeout -> failure, fault -> failure]).
phase(abort,  surface, [time_limit(60)],
      [reached -> failure, timeout -> failure, fault -> failure]).
