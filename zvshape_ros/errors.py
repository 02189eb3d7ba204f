"""The project's one error type: a value given by a user, a client or a file, refused.

Every floor raises :class:`InputError` for input it cannot honour (a move request, a rig
YAML, a recorded gyro series, a node parameter), naming the field, echoing the value and giving
the limit, so one ``except InputError`` serves a service, a CLI or a node start-up alike.
It imports nothing of the package (the bottom floor).
"""

#: Longest echo of a refused value in a message (characters of its repr); the rest is
#: dropped and counted, so a 1 MB string sent by a client never grows a log by 1 MB.
ECHO_LIMIT = 80
#: Sequences longer than this are not repr'd in full just to count what is dropped.
_ECHO_ITEMS = 64


def echo(value, limit=ECHO_LIMIT):
    """``repr(value)`` cut to ``limit`` characters, saying how many were dropped.

    Parameters
    ----------
    value : object
        What a client sent.
    limit : int
        Characters of the repr kept.

    Returns
    -------
    str

    Examples
    --------
    >>> echo("x" * 100)
    "'xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx... (22 characters dropped)"
    >>> echo(1.5)
    '1.5'
    """
    try:
        n = len(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist") else None
    except TypeError:  # a 0-d array
        n = None
    if n is not None and n > _ECHO_ITEMS:
        # a long list: repr the head only (its full repr could be megabytes)
        head = repr(list(value[:_ECHO_ITEMS // 8]))[:limit]
        return f"{head}... ({n} values in all)"
    try:
        text = repr(value)
    except Exception:  # noqa: BLE001 - a client object with a broken __repr__
        text = f"<{type(value).__name__}>"
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text) - limit} characters dropped)"


class InputError(ValueError):
    """An input that cannot be honoured, naming the field, its value and the limit.

    The value is echoed through :func:`echo` (at most 80 characters of its repr).

    Parameters
    ----------
    field : str
        Name of the offending argument, request field or file key, e.g. ``"duration"``
        or ``"rig.pendulum.mass"``.
    value : object
        The value that was given.
    limit : str
        The limit it broke, in words, e.g. ``">= 0.704 s (1/f_d)"``.
    detail : str, optional
        Extra explanation appended to the message.

    Examples
    --------
    >>> err = InputError("zeta", 1.2, "in [0, 1)")
    >>> str(err)
    'zeta = 1.2: must be in [0, 1)'
    """

    def __init__(self, field, value, limit, detail=""):
        self.field = field
        self.value = value
        self.limit = limit
        self.detail = detail
        message = f"{field} = {echo(value)}: must be {limit}"
        if detail:
            message += f" ({detail})"
        super().__init__(message)
