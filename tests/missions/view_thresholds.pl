% A short mission with eq 27 thresholds of its own, for the operator's view
% tests (tests/test_view.py, tests/test_view_browser.py): the page must show
% these, not the defaults of config/mission_defaults.json.  Two poses of
% Table 1, each a guidance move; pose2 has thresholds of its own phase.

mission(view_thresholds, [budget(900),
                          description("two poses with the mission's own eq 27 thresholds")]).

completion([sigma_x(0.09), sigma_y(0.07), sigma_psi(deg(6)), w_e(1.0), w_edot(1.5)]).

initial(dive).

phase(dive,   dive(0.4), [time_limit(60)],
      [reached -> search, timeout -> abort, fault -> abort]).
phase(search, sweep,     [time_limit(120)],
      [target_found -> pose1, timeout -> abort, fault -> abort]).
phase(pose1, pose(2.13, -2.13, 0.0), [time_limit(300), no_progress(120)],
      [reached -> pose2, target_lost -> abort, timeout -> abort, no_progress -> abort,
       fault -> abort]).
phase(pose2, pose(2.13, 0.0, 0.0),   [time_limit(300), no_progress(120),
                                      completion([sigma_x(0.1), sigma_psi(0.12)])],
      [reached -> finish, target_lost -> abort, timeout -> abort, no_progress -> abort,
       fault -> abort]).
phase(finish, surface, [time_limit(60)],
      [reached -> success, timeout -> failure, fault -> failure]).
phase(abort,  surface, [time_limit(60)],
      [reached -> failure, timeout -> failure, fault -> failure]).
