"""The library's own exception, shared by every floor of the package."""


class ShapingError(ValueError):
    """A request the library cannot honour, naming the field, its value and the limit.

    Parameters
    ----------
    field : str
        Name of the offending argument or request field, e.g. ``"duration"``.
    value : object
        The value that was given.
    limit : str
        The limit it broke, in words, e.g. ``">= 0.704 s (1/f_d)"``.
    detail : str, optional
        Extra explanation appended to the message.

    Examples
    --------
    >>> err = ShapingError("zeta", 1.2, "in [0, 1)")
    >>> str(err)
    'zeta = 1.2: must be in [0, 1)'
    """

    def __init__(self, field, value, limit, detail=""):
        self.field = field
        self.value = value
        self.limit = limit
        self.detail = detail
        message = f"{field} = {value!r}: must be {limit}"
        if detail:
            message += f" ({detail})"
        super().__init__(message)
