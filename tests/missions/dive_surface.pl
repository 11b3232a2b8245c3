% The shortest mission that succeeds: dive to 0.4 m and surface (about 24 s
% of simulated time on paper_tank). For tests that need a successful run but
% not what it does on the way (tests/test_zygote.py: the fork server still
% starts a clean run after a fault).

mission(dive_surface, [budget(200)]).

initial(dive).

phase(dive,   dive(0.4), [time_limit(60)], [reached -> finish, timeout -> abort, fault -> abort]).
phase(finish, surface,   [time_limit(60)], [reached -> success, timeout -> failure, fault -> failure]).
phase(abort,  surface,   [time_limit(60)], [reached -> failure, timeout -> failure, fault -> failure]).
