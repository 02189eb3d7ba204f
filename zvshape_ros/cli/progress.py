"""Progress of a running move (or a long analysis) on the terminal, never silence.

On a terminal (stderr is a tty) one line is redrawn in place at most 10 times a second:
a bar, the percentage, the player's status, the elapsed time, θ and the carriage. Anywhere
else (a log file, CI) plain lines are written: one when the status changes ("pre-roll",
"moving", "settling", ...) and one at each quarter of the move, so a log shows where a
move stood without 20 lines a second.
"""

import math
import sys
import time

WIDTH = 24


class MoveProgress:
    """Call it with each ``ExecuteMove`` feedback; :meth:`close` ends the line.

    Examples
    --------
    >>> import io, types
    >>> out = io.StringIO()
    >>> p = MoveProgress("exp 1", stream=out)
    >>> for f in (0.0, 0.3, 0.6, 1.0):
    ...     p(types.SimpleNamespace(progress=f, status="moving", elapsed=f, angle=0.0,
    ...                             carriage_position=0.1 * f))
    >>> p.close()
    >>> print(out.getvalue().strip())
    exp 1: moving
    exp 1: 25%
    exp 1: 50%
    exp 1: 100%
    """

    def __init__(self, label, stream=None):
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._next_draw = 0.0
        self._status = None
        self._quarter = 0
        self._drawn = False

    def __call__(self, fb):
        progress = max(0.0, min(1.0, float(fb.progress)))
        if self.tty:
            now = time.monotonic()
            if now < self._next_draw and progress < 1.0:
                return
            self._next_draw = now + 0.1
            filled = int(round(progress * WIDTH))
            angle = math.degrees(fb.angle) if math.isfinite(fb.angle) else math.nan
            self.stream.write(f"\r  {self.label} [{'#' * filled}{'.' * (WIDTH - filled)}] "
                              f"{progress:4.0%} {fb.elapsed:5.2f} s  theta {angle:+6.2f} deg  "
                              f"carriage {fb.carriage_position:+.3f} m  {fb.status[:30]:30s}")
            self.stream.flush()
            self._drawn = True
            return
        if fb.status != self._status:
            self._status = fb.status
            self.stream.write(f"{self.label}: {fb.status}\n")
        quarter = int(progress * 4 + 1e-9)
        if quarter > self._quarter:
            self._quarter = quarter
            self.stream.write(f"{self.label}: {quarter * 25}%\n")
        self.stream.flush()

    def close(self):
        if self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()


def counter(k, n, what, stream=None):
    """``[k/n] what`` on its own line (long analyses: one line per item, before it)."""
    stream = stream or sys.stderr
    stream.write(f"[{k}/{n}] {what}\n")
    stream.flush()
