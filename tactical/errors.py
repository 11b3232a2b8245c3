"""Exceptions of the tactical level (each subclasses a builtin)."""


class TacticalError(Exception):
    """Base class of every tactical-level error."""


class TacticalParamError(TacticalError, ValueError):
    """A tactical parameter (or the config it is read from) is invalid; the
    message names the parameter."""


class TacticalInputError(TacticalError, ValueError):
    """A message handed to the tactical level is malformed; the message names
    the offending field."""
