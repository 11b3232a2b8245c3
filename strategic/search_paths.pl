/*  Where the project's files are: the file search path `phoenix` and the
    project root.

    Loading this module (as `:- use_module(search_paths)` from a sibling
    in strategic/) defines user:file_search_path(phoenix, Root) once, with
    Root the repository this file is in, so that the other modules load
    each other and the bridge as phoenix(strategic/driver),
    phoenix(bridge/prolog/bridge_client), whatever the working directory.
*/

:- module(search_paths,
          [ project_root/1              % -Root
          ]).

:- multifile user:file_search_path/2.
:- dynamic user:file_search_path/2.

:- prolog_load_context(directory, Dir),
   file_directory_name(Dir, Root),
   (   user:file_search_path(phoenix, Root)
   ->  true
   ;   assertz(user:file_search_path(phoenix, Root))
   ).

/** <module> The project's file search path and root

The data the strategic level reads (missions/, config/) is found under
project_root/1; its source under the `phoenix` file search path.
*/

%!  project_root(-Root:atom) is det.
%
%   Root is the folder of the project's data: $PHOENIX_ROOT when that
%   environment variable is set and not empty (the launcher sets it), else
%   the repository this module was loaded from (the `phoenix` path).

project_root(Root) :-
    (   getenv('PHOENIX_ROOT', Root), Root \== ''
    ->  true
    ;   absolute_file_name(phoenix('.'), Root, [file_type(directory), access(exist)])
    ).
