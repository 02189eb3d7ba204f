"""The player's output: the one interface of the three ways a move leaves the player.

- :class:`~zvshape_ros.nodes.player.stream.SetpointStream`: a ``Setpoint`` per tick at ``rate``
  from a thread of the player (``stream_process: false``, and always on ``use_sim_time``);
- :class:`~zvshape_ros.nodes.player.stream_proc.StreamProcess`: the same loop in a process of its
  own (``stream_process: true``);
- :class:`~zvshape_ros.nodes.player.trajectory.TrajectoryOutput`: each move as one
  ``JointTrajectory`` for a trajectory controller (``output: joint_trajectory``), whose
  thread only keeps the controller's time in the same tick numbers.

Each is a :class:`SetpointOutput`; :mod:`zvshape_ros.nodes.player.outputs` picks one by
name (``OUTPUTS``) and builds it from the player's parameters. What the player reads of a
move while it plays is a :class:`Program`.

Times: a *tick* is one sample period (``period_ns``) of the output's time line; tick
``n`` is stamped ``epoch_wall_ns + n * period_ns`` on the node's clock (the wall clock,
or a lockstep rig's ``/clock``). Positions are in m, velocities in m/s, accelerations in
m/s^2.
"""

import abc


class Program:
    """One move's program as the output's caller reads it while it plays.

    :class:`~zvshape_ros.nodes.player.stream.MoveProgram` holds the samples and counts what
    happened to them in this process; :class:`~zvshape_ros.nodes.player.stream_proc.RemoteProgram`
    holds the same samples and reads the counts from the stream process. Both have:

    ``move_id``
        The move's number (the ``move_id`` of its setpoints).
    ``position``, ``velocity``, ``acceleration``
        The samples [m, m/s, m/s^2]: ``preroll`` samples of rest at the start position,
        then the trajectory; a splice (:meth:`SetpointOutput.replace`) shortens or
        lengthens them from its sample on.
    ``preroll``
        Samples of rest before the trajectory's sample 0.
    ``planned``
        Samples of the trajectory as planned (before any splice).
    ``stop_index``
        First sample of a spliced stop ramp, -1 if none.
    ``done``
        A ``threading.Event`` set once the last sample is out (or the output ended).

    and the progress, written by the output's thread (or its process) and read by others:

    ``index``
        The next sample to send (index into the whole program).
    ``start_seq``, ``start_stamp_ns``
        The tick and the stamp [ns] of the trajectory's sample 0; -1 and 0 until it is out.
    ``sent``
        Trajectory (and stop ramp) samples sent; pre-roll samples do not count.
    ``late``, ``missed``, ``max_lateness_ns``, ``publish_ns``
        Samples sent later than ``late_threshold``, ticks skipped, the largest lateness
        [ns], and the steady clock [ns] of each trajectory sample's publication (the
        stream process fills these in when the move is done: 0 and [] before).
    """

    @property
    def length(self):
        """Samples in the program now (a splice shortens or lengthens it)."""
        return len(self.position)

    @property
    def started(self):
        """True once the trajectory's sample 0 is out."""
        return self.start_seq >= 0

    @property
    def move_index(self):
        """Trajectory samples already sent (0 during the pre-roll)."""
        return max(self.index - self.preroll, 0)


class SetpointOutput(abc.ABC):
    """What the player uses of its output. All methods may be called from any thread but
    the output's own; the output's thread (or process) writes the numbers below, which
    are read without a lock (each is one int or float). The stream process has
    :meth:`play`, :meth:`replace`, :meth:`set_hold` and the setters of
    ``late_threshold`` and ``max_catch_up`` answered by its child (within a tick once it
    streams; before, they wait for it up to its ``START_TIMEOUT``), and raises
    RuntimeError from them once the child is gone.

    Attributes every output has (instance attributes or properties):

    ``rate`` : float
        Samples per second of the programs it plays [Hz].
    ``period_ns`` : int
        One tick, ``round(1e9 / rate)`` [ns].
    ``seq`` : int
        The next tick: one more than the newest tick sent (the trajectory controller: than
        the sample the controller is at now).
    ``late_threshold``, ``max_catch_up`` : float
        A tick sent more than ``late_threshold`` after its deadline counts as late; beyond
        ``max_catch_up`` of lateness the loop skips ahead [s]. Settable at any time (the
        trajectory controller keeps them and has no use for them).

    Attributes with a default here (an output without them has nothing to say):
    ``epoch_wall_ns``, ``lateness_ns``; methods with a default: :meth:`on_time_line`,
    :meth:`stop_following`. An output may have more, outside the protocol (the stream
    thread's ``sent_stamps()``, which its :meth:`on_time_line` reads).
    """

    #: The stamp of tick 0 [ns on the node's clock]; 0 until it is known (following a
    #: clock: until the first ``/clock``; the stream process: until it streams).
    epoch_wall_ns = 0
    #: How late the newest tick went out [ns]: 0 for an output that sends no ticks (the
    #: trajectory controller); following a simulated clock, which sets the pace, 0 after
    #: a tick that waited for it.
    lateness_ns = 0

    @classmethod
    @abc.abstractmethod
    def for_player(cls, node, params, sim_time):
        """The output as the player node ``node`` wants it, from its ``params``
        (:class:`~zvshape_ros.nodes.parameters.Parameters`) and its ``use_sim_time``;
        not started yet."""

    # --- life cycle ---
    @abc.abstractmethod
    def start(self):
        """Start the output's thread (or process); returns at once."""

    @abc.abstractmethod
    def close(self):
        """Stop the output's thread (or process) and wait for it (a few seconds at most)."""

    # --- the hold ---
    @property
    @abc.abstractmethod
    def hold_position(self):
        """The held position [m] between moves, or None before one is known (nothing is
        sent before). After a move: where the move ended, as sent."""

    @abc.abstractmethod
    def set_hold(self, position):
        """Hold ``position`` [m] between moves from now on; True. Refused (False, nothing
        changes) while a program plays. An output that knows the axis' limits reaches a
        new hold by a ramp within them, never by a step."""

    # --- moves ---
    @property
    @abc.abstractmethod
    def busy(self):
        """True while a program plays."""

    @abc.abstractmethod
    def play(self, program):
        """Play ``program`` (a :class:`~zvshape_ros.nodes.player.stream.MoveProgram`) from the
        next tick on. Returns the :class:`Program` to read its progress from and wait on
        (``done``): ``program`` itself, or its view in the stream process. Raises
        RuntimeError if there is no hold yet, a program still plays, or the output is
        gone."""

    @abc.abstractmethod
    def replace(self, program, at, stop):
        """From sample ``at`` of ``program`` (the one :meth:`play` returned) on, send the
        ``stop`` arrays (position, velocity, acceleration: a ramp to rest from the
        program's state at sample ``at``) instead; the program's arrays are spliced
        (:func:`~zvshape_ros.nodes.player.stream.splice`). True if done; False, and nothing
        changes, if the output has already sent sample ``at`` (the trajectory controller:
        if its controller is less than ``SPLICE_MARGIN`` before it) or the program no
        longer plays."""

    # --- what the player watches ---
    @abc.abstractmethod
    def subscription_count(self):
        """Subscriptions matched by the output's publisher (int)."""

    def on_time_line(self, stamp_ns):
        """True if ``stamp_ns`` [ns] is a tick of the output's present time line: a rig
        whose state comes from the setpoint of that stamp follows the output (it stamps
        the output's time, not its own clock). False while the epoch is not known.

        Default: a tick of the grid ``epoch_wall_ns + n * period_ns``, n >= 0."""
        epoch = self.epoch_wall_ns
        return bool(epoch) and stamp_ns >= epoch and (stamp_ns - epoch) % self.period_ns == 0

    def stop_following(self):
        """From now on pace by the steady clock only, not a simulated clock (a shutdown:
        the stop ramp goes out whatever the simulation's pace). Default: nothing to do
        (an output that never follows a clock)."""
