"""Exceptions of the execution package (they subclass builtins)."""


class ExecutionError(Exception):
    """Base class of every error raised by the execution package."""


class ExecutionInputError(ExecutionError, ValueError):
    """A received message or argument is malformed.

    Attributes
    ----------
    field : str
        The offending field ('' when the message as a whole is wrong).
    """

    def __init__(self, reason, field=""):
        super().__init__(f"{field}: {reason}" if field else reason)
        self.reason = reason
        self.field = field
