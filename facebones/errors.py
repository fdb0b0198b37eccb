"""The one exception type the public API raises for bad input."""


class FacebonesError(ValueError):
    """Bad input or an impossible request.

    The message is one line: what is wrong, where, and what to do. The CLI prints it
    as ``facebones: error: <message>`` and exits with status 2.
    """
