"""The errors of the bag floor: what cannot be written or read, and what was recovered.

Errors are :class:`BagError` (:class:`BagWriteError` for a failed recording); partial
recoveries are :class:`BagWarning` objects in ``Bag.warnings`` / ``Run.warnings`` (and
also emitted with :func:`warnings.warn`).
"""

from __future__ import annotations

import dataclasses


class BagError(Exception):
    """A bag cannot be written or read; the message names the file and topic."""


@dataclasses.dataclass(frozen=True)
class BagWarning:
    """Something was wrong with a bag but part of it could be read.

    Attributes
    ----------
    path : str
        The file concerned.
    message : str
        What happened, for a user.
    messages_recovered : int
        Messages read before the damage.
    bytes_recovered : int
        Bytes of the file up to the end of the last intact record.
    bytes_lost : int
        Bytes after that point.
    messages_expected : int or None
        Message count from metadata.yaml if there is one, else None (unknown).
    kind : str
        What was lost: ``"no_metadata"`` (a bag folder without metadata.yaml),
        ``"no_summary"`` (an MCAP that was never closed: whole chunks, no summary),
        ``"truncated"`` (an MCAP cut inside a record) or ``"damaged"`` (unparsable).
    """

    path: str
    message: str
    messages_recovered: int = 0
    bytes_recovered: int = 0
    bytes_lost: int = 0
    messages_expected: int | None = None
    kind: str = ""

    def __str__(self):
        return self.message


class BagWriteError(BagError):
    """Writing a bag failed (disk full, I/O error): raised once, the recorder is then failed.

    Attributes
    ----------
    path : pathlib.Path
        The bag folder.
    os_error : OSError
        What the operating system said.
    """

    def __init__(self, message, path, os_error):
        super().__init__(message)
        self.path, self.os_error = path, os_error
