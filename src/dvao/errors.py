"""The one exception type that user-facing code raises for bad input."""


class DvaoError(Exception):
    """A problem with the user's input or environment, reported as one line.

    The command line prints ``dvao: error: <message>`` and exits with status 2; library callers
    can catch it. Messages say what is wrong and, where possible, what to do.
    """
