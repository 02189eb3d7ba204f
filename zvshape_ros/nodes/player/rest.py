"""Is the pendulum at rest? What the player sees of the swing before a move starts.

The player polls the evaluator's angle stream (``PendulumAngle``, the newest sample only,
a few tens of times a second: no callback per 1 kHz sample). :class:`SwingMeter` keeps the
rates it saw, with their stamps, and gives the swing's amplitude from those of the last
period of the lowest mode: ``sqrt(2) std(theta') / w0`` (a swing ``A cos(w0 t)`` has
``std(theta') = A w0 / sqrt(2)`` over a period). The standard deviation, not the largest
value, because it leaves a gyro's bias out and averages its noise (the ADXRS300 of the
simulated rigs at rest, polled at 50 Hz: 0.12 deg on the paper's pendulum, 0.24 deg on the
two-mode crane's mode 1, means over 20 seeds, against 0.24 and 0.53 deg for the largest
value). The rate, not the angle, because
the evaluator's angle is integrated from the last move's start (NaN before the first) and
drifts with the bias between moves. On a two-mode crane the hook's gyro carries both
modes; dividing by mode 1's w0 overstates mode 2's share, which errs on the side of waiting.
"""

import collections
import math

#: Rates older than this [s] are dropped (the longest period the meter needs).
KEEP = 30.0


class SwingMeter:
    """The newest angle samples seen, and the swing amplitude they show.

    Examples
    --------
    >>> meter = SwingMeter()
    >>> w = 2 * math.pi * 1.42
    >>> for k in range(40):                       # polled every 25 ms, a 0.01 rad swing
    ...     meter.add(k * 25_000_000, 0.02 + 0.01 * w * math.sin(w * k * 0.025))
    >>> round(meter.amplitude(period=1 / 1.42, omega=w), 3)   # (the bias 0.02 rad/s left out)
    0.01
    >>> meter.amplitude(period=2.0, omega=w) is None   # not seen for a whole period yet
    True
    """

    def __init__(self):
        self._samples = collections.deque()      # (stamp [ns], rate [rad/s])

    def add(self, stamp_ns, rate):
        """One polled sample; a stamp that goes back (a restarted rig) starts afresh, the
        same sample polled twice is counted once."""
        samples = self._samples
        if samples and stamp_ns <= samples[-1][0]:
            if stamp_ns == samples[-1][0]:
                return
            samples.clear()
        if not math.isfinite(rate):
            return
        samples.append((int(stamp_ns), float(rate)))
        while samples[0][0] < stamp_ns - KEEP * 1e9:
            samples.popleft()

    def amplitude(self, period, omega):
        """Swing amplitude [rad] over the last ``period`` [s] of samples (``sqrt(2)
        std(rate) / omega``, ``omega`` [rad/s]), or None if the samples do not span a whole
        period yet."""
        samples = list(self._samples)   # a copy, taken at once: add() may run in another thread
        if not samples:
            return None
        newest = samples[-1][0]
        since = newest - int(period * 1e9)
        if samples[0][0] > since:
            return None
        rates = [r for s, r in samples if s >= since]
        mean = math.fsum(rates) / len(rates)
        var = math.fsum((r - mean) ** 2 for r in rates) / len(rates)
        return math.sqrt(2.0 * var) / omega

    def seen_for(self):
        """How long [s] the samples kept span."""
        samples = list(self._samples)
        return (samples[-1][0] - samples[0][0]) * 1e-9 if samples else 0.0
