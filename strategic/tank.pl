/*  The tank as text: "Xmin,Xmax,Ymin,Ymax,SonarX[,CylinderR]" (m), as the
    launcher passes it (run.pl --tank, the console's PHOENIX_TANK).
*/

:- module(tank,
          [ tank_string/2               % +Text, -Tank
          ]).
:- use_module(library(error)).
:- use_module(library(apply)).

/** <module> Tank text

The tank the mission validator checks poses against,
tank(Xmin, Xmax, Ymin, Ymax, SonarX, CylinderR) in metres (or tank/5
without the cylinder's radius; mission:default_tank/1),
read from the text form the launcher writes (run/supervisor.py tank_arg).
*/

%!  tank_string(+Text, -Tank) is det.
%
%   Tank is tank(Xmin, Xmax, Ymin, Ymax, SonarX, CylinderR) from Text =
%   "Xmin,Xmax,Ymin,Ymax,SonarX,CylinderR", or tank(Xmin, Xmax, Ymin, Ymax,
%   SonarX) from five numbers (numbers in m, blanks allowed around them).
%   Raises domain_error(tank_text, Text) unless Text is five or six numbers
%   with Xmin < Xmax, Ymin < Ymax, SonarX >= 0 and CylinderR > 0.

tank_string(Text, Tank) :-
    must_be(text, Text),
    split_string(Text, ",", " ", Parts),
    (   ( length(Parts, 5) ; length(Parts, 6) ),
        maplist([P, N]>>catch(number_string(N, P), _, fail), Parts, Ns),
        Ns = [X0, X1, Y0, Y1, Sx|Rest],
        X0 < X1, Y0 < Y1, Sx >= 0,
        (   Rest = [] -> true ; Rest = [R], R > 0 )
    ->  Tank =.. [tank|Ns]
    ;   domain_error(tank_text, Text)
    ).

:- multifile prolog:error_message//1.

prolog:error_message(domain_error(tank_text, Text)) -->
    [ 'tank ~w: expected five or six numbers Xmin,Xmax,Ymin,Ymax,SonarX[,CylinderR] (m) with Xmin < Xmax, Ymin < Ymax, SonarX >= 0, CylinderR > 0'-[Text] ].
