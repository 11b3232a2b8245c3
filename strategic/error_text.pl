/*  The text of an error, for a log line or a message to the user.
*/

:- module(error_text,
          [ error_text/2                % +Error, -Text
          ]).

/** <module> Error text

One place that turns an exception term into the one-line text SWI-Prolog
would print for it: the driver's transport errors (events.jsonl), the
console's mission outcome and the mission reader's "cannot read" errors.
*/

%!  error_text(+Error, -Text:string) is det.
%
%   Text is the message of Error without its context (for error(Formal,
%   Context), the message of Formal as prolog:error_message//1 or the
%   system's messages give it), without leading or trailing blanks; Error
%   written with ~q if no message is defined for it.

error_text(E, Text) :-
    (   message_lines(E, Lines)
    ->  with_output_to(string(Text0),
                       print_message_lines(current_output, '', Lines)),
        split_string(Text0, "", " \n", [Text])
    ;   format(string(Text), "~q", [E])
    ).

message_lines(error(Formal, _), Lines) :-
    catch(phrase(prolog:error_message(Formal), Lines), _, fail), !.
message_lines(error(Formal, _), Lines) :- !,
    % the system's text for an ISO error term (library messages), context left out
    catch('$messages':translate_message(error(Formal, _), Lines, []), _, fail),
    Lines \== [].
message_lines(E, Lines) :-
    catch(phrase(prolog:message(E), Lines), _, fail).
