"""The one exception type the public API raises for bad input, and the words of its messages."""


class FacebonesError(ValueError):
    """Bad input or an impossible request.

    The message is one line: what is wrong, where, and what to do. The CLI prints it
    as ``facebones: error: <message>`` and exits with status 2.
    """


#: API parameter → CLI option, for the messages of :class:`facebones.api.ParameterError`.
OPTION_OF = {
    "bones": "--bones",
    "density": "--density",
    "seed": "--seed",
    "runs": "--runs",
    "up": "--up",
    "forward": "--forward",
    "landmarks": "--landmarks",
    "expressions": "--expressions",
    "clips": "--no-clips",
    "mesh_or_path": "input",
    "workers": "--workers",
    "format": "--format",
}


def error_line(exc: BaseException) -> str:
    """The one line ``facebones`` prints for an error (also a failed asset's ``error`` in a batch manifest).

    A :class:`~facebones.errors.FacebonesError` gives ``facebones: error: <message>`` (a
    :class:`~facebones.api.ParameterError` named by its option); anything else is an internal error.
    """
    if isinstance(exc, FacebonesError):
        param = getattr(exc, "param", None)  # facebones.api.ParameterError: name the option
        msg = f"{OPTION_OF.get(param, param)} {exc.detail}" if param else str(exc)
        return f"facebones: error: {msg}"
    return (
        f"facebones: error: internal error ({type(exc).__name__}: {exc}); rerun with --debug and report it"
    )


def count(n: int, noun: str, plural: str | None = None) -> str:
    """``"1 part"``, ``"3 parts"``, ``"2 vertices"``: a number and its noun, in the right number.

    Examples
    --------
    >>> count(1, "part"), count(3, "part"), count(2, "vertex", "vertices")
    ('1 part', '3 parts', '2 vertices')
    """
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"
