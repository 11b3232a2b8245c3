/*  The tank as text: "Xmin,Xmax,Ymin,Ymax,SonarX" (m), as the launcher
    passes it (run.pl --tank, the console's PHOENIX_TANK).
*/

:- module(tank,
          [ tank_string/2               % +Text, -Tank
          ]).
:- use_module(library(error)).
:- use_module(library(apply)).

/** <module> Tank text

The tank the mission validator checks poses against,
tank(Xmin, Xmax, Ymin, Ymax, SonarX) in metres (mission:default_tank/1),
read from the text form the launcher writes (tools/mission.py tank_arg).
*/

%!  tank_string(+Text, -Tank) is det.
%
%   Tank is tank(Xmin, Xmax, Ymin, Ymax, SonarX) from Text =
%   "Xmin,Xmax,Ymin,Ymax,SonarX" (numbers in m, blanks allowed around
%   them).  Raises domain_error(tank_text, Text) unless Text is five
%   numbers with Xmin < Xmax, Ymin < Ymax and SonarX >= 0.

tank_string(Text, tank(X0, X1, Y0, Y1, Sx)) :-
    must_be(text, Text),
    split_string(Text, ",", " ", Parts),
    (   length(Parts, 5),
        maplist([P, N]>>catch(number_string(N, P), _, fail), Parts, [X0, X1, Y0, Y1, Sx]),
        X0 < X1, Y0 < Y1, Sx >= 0
    ->  true
    ;   domain_error(tank_text, Text)
    ).

:- multifile prolog:error_message//1.

prolog:error_message(domain_error(tank_text, Text)) -->
    [ 'tank ~w: expected five numbers Xmin,Xmax,Ymin,Ymax,SonarX (m) with Xmin < Xmax, Ymin < Ymax, SonarX >= 0'-[Text] ].
