"""The one exception type that the command line turns into a one-line message."""


class NeuroAnimatorError(Exception):
    """A problem with the user's input (a file, a model, an array), stated in one line.

    The command line prints `neuroanimator: error: <message>` and exits non-zero, without a
    traceback; library callers can catch it like any other exception.
    """
