/*  Event-based completion of a pose manoeuvre: Marco & Healey (AUV '96),
    section 7, eq 27.

    sigma(t) = w_e |e(t)| + w_edot |edot(t)|           (27)

    per control direction X, Y, psi, with

      e    = (X_com - X_v,  Y_com - Y_v,  wrap(psi_com - psi))
      edot = (0 - Xdot,     0 - Ydot,     0 - r)

    Choice of sources (the paper leaves edot open, docs/MODEL.md section 7):
    the position X_v, Y_v is the sonar fix (eq 19), as in the experiment
    ("the transition was based on position errors from the sonar ranges, not
    from the model estimates"); the X, Y rates Xdot, Ydot are the ones the
    tactical level computes from the last two sonar fixes (fields of the
    'fix' event); the heading rate is the gyro's r.  The set-point is
    constant during a phase, so its rates are zero.

    The manoeuvre is reached when every sigma_i < sigma_oi (strictly) on
    `dwell` consecutive fix events (dwell = 1 is the paper's rule).

    The defaults (sigma_oX = sigma_oY = 0.08 m, sigma_opsi = 0.1 rad,
    w_e = w_edot = 1, dwell 1) are read from config/mission_defaults.json,
    the one source of these numbers that the Python tools read too.
*/

:- module(completion,
          [ mission_defaults/1,         % -Dict: config/mission_defaults.json
            completion_defaults/1,      % -Completion
            completion_override/3,      % +Options, +Completion0, -Completion
            completion_option/1,        % ?OptionName
            pose_sigma/4,               % +Pose, +Fix, +Completion, -Sigma
            sigma_below/2,              % +Sigma, +Completion
            completion_update/5,        % +Completion, +Sigma, +Dwell0, -Dwell, -Reached
            progress_measure/3,         % +Sigma, +Completion, -Measure
            wrap_angle/2                % +Angle, -Wrapped
          ]).
:- use_module(library(error)).
:- use_module(library(lists)).
:- use_module(library(apply)).
:- use_module(library(http/json)).
:- use_module(search_paths).

% Arithmetic compiled to virtual-machine instructions rather than calls of
% is/2 and the comparisons: they run on every event.  The flag holds for
% this file only; the results are the same (the same C functions, in the
% same order).
:- set_prolog_flag(optimise, true).

% The dicts' keys are read with :</2 and get_dict/3 on the path every fix
% takes (one builtin call each, where the functional notation's ./3 is two
% calls); when a key is missing, the functional notation's reads run, so
% that the error is the one they raise.

/** <module> Eq 27 completion test

A Completion is a dict

    completion{sigma_x: Sx, sigma_y: Sy, sigma_psi: Spsi,
               w_e: We, w_edot: Wedot, dwell: N}

with thresholds in m, m, rad, dimensionless positive weights (the paper's
w_e weighs m and rad, w_edot m/s and rad/s: with w = 1 the sum is read in
metres resp. radians with one second as the rate's time scale) and N a
positive integer number of consecutive fixes.

A Sigma is a dict sigma{x: SigX, y: SigY, psi: SigPsi} (m, m, rad).
*/

%!  mission_defaults(-Defaults:dict) is det.
%
%   Defaults is the JSON object of config/mission_defaults.json (keys as
%   atoms).  The file is found as $PHOENIX_ROOT/config/mission_defaults.json
%   when that environment variable is set, else in the repository
%   (search_paths:project_root/1).  Raises existence_error(file, Path) if it is missing.

mission_defaults(Defaults) :-
    defaults_file(File),
    (   exists_file(File)
    ->  true
    ;   existence_error(file, File)
    ),
    setup_call_cleanup(open(File, read, In, [encoding(utf8)]),
                       json_read_dict(In, Defaults, [value_string_as(atom)]),
                       close(In)).

defaults_file(File) :-
    project_root(Root),
    directory_file_path(Root, 'config/mission_defaults.json', File).

%!  completion_defaults(-Completion:dict) is det.
%
%   The eq 27 settings of config/mission_defaults.json as a Completion
%   dict (keys sigma_x_m -> sigma_x, sigma_y_m -> sigma_y, sigma_psi_rad ->
%   sigma_psi, w_e, w_edot, dwell_fixes -> dwell).  Raises a domain_error
%   naming the key if the file holds an unusable value.

completion_defaults(C) :-
    mission_defaults(D),
    default_key(D, sigma_x_m, Sx),
    default_key(D, sigma_y_m, Sy),
    default_key(D, sigma_psi_rad, Spsi),
    default_key(D, w_e, We),
    default_key(D, w_edot, Wd),
    default_key(D, dwell_fixes, N),
    must_be(positive_integer, N),
    C = completion{sigma_x: Sx, sigma_y: Sy, sigma_psi: Spsi,
                   w_e: We, w_edot: Wd, dwell: N}.

default_key(D, Key, Value) :-
    (   get_dict(Key, D, V0)
    ->  true
    ;   existence_error(mission_default, Key)
    ),
    (   number(V0), V0 > 0
    ->  (integer(V0), Key == dwell_fixes -> Value = V0 ; Value is float(V0))
    ;   domain_error(positive_number(Key), V0)
    ).

%!  completion_option(?Name) is nondet.
%
%   Name is an option of completion([...]) lists in a mission file:
%   sigma_x, sigma_y (m), sigma_psi (rad, or deg(D)), w_e, w_edot, dwell.

completion_option(sigma_x).
completion_option(sigma_y).
completion_option(sigma_psi).
completion_option(w_e).
completion_option(w_edot).
completion_option(dwell).

%!  completion_override(+Options:list, +C0:dict, -C:dict) is det.
%
%   C is C0 with every Name(Value) of Options replacing its key.  Options
%   must already be valid (see mission:validate_mission/3); deg(D) values
%   of sigma_psi are converted to radians.

completion_override([], C, C).
completion_override([Opt|Opts], C0, C) :-
    Opt =.. [Name, V0],
    option_value(Name, V0, V),
    put_dict(Name, C0, V, C1),
    completion_override(Opts, C1, C).

option_value(dwell, V, V) :- !.
option_value(_, deg(D), V) :- !, V is float(D)*pi/180.
option_value(_, V0, V) :- V is float(V0).

%!  pose_sigma(+Pose, +Fix:dict, +Completion:dict, -Sigma:dict) is det.
%
%   Eq 27 for the set-point Pose = pose(X_com, Y_com, Psi_com) (m, m, rad)
%   at the fix event Fix (keys X_v, Y_v, Xdot, Ydot, psi, r in SI units).
%   Sigma = sigma{x:, y:, psi:}, each w_e |e_i| + w_edot |edot_i|.

pose_sigma(pose(Xc, Yc, Pc), Fix, C, sigma{x: Sx, y: Sy, psi: Sp}) :-
    must_be(dict, Fix),
    fix_number(Fix, 'X_v', Xv),
    fix_number(Fix, 'Y_v', Yv),
    fix_number(Fix, 'Xdot', Xd),
    fix_number(Fix, 'Ydot', Yd),
    fix_number(Fix, psi, Psi),
    fix_number(Fix, r, R),
    Ex is Xc - Xv,
    Ey is Yc - Yv,
    wrap_angle(Pc - Psi, Ep),
    Edx is 0.0 - Xd,                    % Xdot_com = 0: constant set-point
    Edy is 0.0 - Yd,
    Edp is 0.0 - R,
    (   _{w_e: We0, w_edot: Wd0} :< C
    ->  We = We0, Wd = Wd0
    ;   We = C.w_e, Wd = C.w_edot       % a key missing: ./3's error
    ),
    Sx is We*abs(Ex) + Wd*abs(Edx),     % eq 27, X
    Sy is We*abs(Ey) + Wd*abs(Edy),     % eq 27, Y
    Sp is We*abs(Ep) + Wd*abs(Edp).     % eq 27, psi

fix_number(Fix, Key, V) :-
    (   get_dict(Key, Fix, V0)
    ->  true
    ;   existence_error(fix_field, Key)
    ),
    (   number(V0)
    ->  V = V0
    ;   type_error(number, Key=V0)
    ).

%!  sigma_below(+Sigma:dict, +Completion:dict) is semidet.
%
%   True when every component of Sigma is strictly below its threshold
%   sigma_oX, sigma_oY, sigma_opsi (section 7, after eq 27).

sigma_below(S, C) :-
    (   _{x: X, y: Y, psi: P} :< S,
        _{sigma_x: Sx, sigma_y: Sy, sigma_psi: Sp} :< C
    ->  X < Sx,
        Y < Sy,
        P < Sp
    ;   S.x < C.sigma_x,                % a key missing: ./3's error
        S.y < C.sigma_y,
        S.psi < C.sigma_psi
    ).

%!  completion_update(+Completion, +Sigma, +Dwell0, -Dwell, -Reached) is det.
%
%   One fix event: Dwell is the number of consecutive fixes (including
%   this one) on which sigma_below/2 held; it resets to 0 on a fix that
%   fails.  Reached is `true` once Dwell >= Completion.dwell, else `false`.

completion_update(C, S, D0, D, Reached) :-
    (   sigma_below(S, C)
    ->  D is D0 + 1
    ;   D = 0
    ),
    (   get_dict(dwell, C, N0) -> N = N0 ; N = C.dwell ),
    (   D >= N
    ->  Reached = true
    ;   Reached = false
    ).

%!  progress_measure(+Sigma, +Completion, -Measure:float) is det.
%
%   The no_progress measure: the worst axis of eq 27 relative to its
%   threshold, max(sigma_x/sigma_oX, sigma_y/sigma_oY, sigma_psi/sigma_opsi)
%   (dimensionless; the thresholds of eq 27 are met iff Measure < 1).
%   The executive records the best (smallest) Measure of a phase;
%   no_progress(S) fires when it has not improved for S seconds.

progress_measure(S, C, M) :-
    (   _{x: X, y: Y, psi: P} :< S,
        _{sigma_x: Sx, sigma_y: Sy, sigma_psi: Sp} :< C
    ->  M is max(X/Sx, max(Y/Sy, P/Sp))
    ;   M is max(S.x/C.sigma_x, max(S.y/C.sigma_y, S.psi/C.sigma_psi))
    ).

%!  wrap_angle(+Angle:number, -Wrapped:float) is det.
%
%   Wrapped is Angle (rad, an evaluable expression) reduced to (-pi, pi].
%   The strategic level's own copy of common/angles.py's wrap_pi: a
%   Prolog level cannot call the Python one; tests/test_agreement.py
%   checks that both give the same bits on the angles the levels form.

wrap_angle(A0, W) :-
    A is float(A0),
    W0 is A - 2*pi*floor((A + pi)/(2*pi)),     % in [-pi, pi)
    (   W0 =< -pi
    ->  W is W0 + 2*pi
    ;   W = W0
    ).
