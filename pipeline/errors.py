"""Errors the command line reports as one line, without a traceback."""

__all__ = ["InputError"]


class InputError(ValueError):
    """Bad user input: a missing or unreadable file, a wrong parameter, frames that do not fit.

    The message says what was expected and what came; the command line prints it on one line and
    exits with status 2.
    """
