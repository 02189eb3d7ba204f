"""Republish a recorded bag to the live ROS graph with its original timing (like ros2 bag play).

The recorded CDR bytes are published unchanged (header stamps stay the recorded ones), on
the QoS the bag's offered_qos_profiles give, spaced by the bag's log times / --rate.
The graph is the environment's: ROS_DOMAIN_ID as set, DDS on loopback unless
--network rig. A live evaluator (zvshape launch --nodes evaluator) consumes /zvshape/gyro
and /zvshape/move_event from it and publishes its own report.

Examples:
  zvshape replay bags/examples/ideal_proposed
  zvshape replay run.mcap --topics /zvshape/gyro /zvshape/move_event --rate 2 --loop
"""

import sys
import time

from zvshape_ros.cli.analyze import positive_float


def add_arguments(parser):
    parser.add_argument("bag", metavar="BAG", help="rosbag2 folder or .mcap file")
    parser.add_argument("--rate", type=positive_float, default=1.0,
                        help="speed factor (default 1: original timing)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                        help="replay only these topics (default all)")
    parser.add_argument("--exclude", nargs="+", metavar="TOPIC", default=(),
                        help="topics not to replay (e.g. /zvshape/report when a live evaluator runs)")
    parser.add_argument("--loop", action="store_true", help="start again at the end (Ctrl-C stops)")
    parser.add_argument("--start-delay", type=float, default=1.0,
                        help="wait after creating the publishers so subscribers match [s] (default 1)")
    parser.add_argument("--clock", action="store_true",
                        help="publish the bag's log time on /clock, for nodes run with "
                             "use_sim_time:=true (as ros2 bag play --clock)")


def load_messages(path, topics=None, exclude=()):
    """``(topics, messages, warnings)`` for the replayer.

    Raises
    ------
    zvshape_ros.bag.errors.BagError
        Unreadable bag, or an unknown topic in ``topics`` (the message lists the bag's).
    """
    import warnings

    from zvshape_ros.bag.reader import open_bag
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        bag = open_bag(path)
    sel = [t for t in (topics or bag.topics) if t not in set(exclude)]
    qos = {topic: profiles[0] for topic, profiles in bag.offered_qos.items() if profiles}
    messages = [(topic, t, raw) for topic, _, t, raw in bag.raw_messages(sel)]
    return ({t: (bag.topics[t][0], qos.get(t)) for t in sel}, messages,
            [str(w) for w in bag.warnings])


def run(args):
    from zvshape_ros.bag.errors import BagError

    try:
        topics, messages, warns = load_messages(args.bag, args.topics, args.exclude)
    except BagError as err:
        print(f"zvshape replay: error: {err}", file=sys.stderr)
        return 1
    for w in warns:
        print(f"zvshape replay: warning: {w}", file=sys.stderr)
    if not messages:
        print(f"zvshape replay: error: {args.bag}: no message on {sorted(topics)}", file=sys.stderr)
        return 1

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from zvshape_ros.nodes.replayer import ReplayerNode

    rclpy.init()
    node = None
    try:
        try:
            node = ReplayerNode(topics, messages, rate=args.rate, loop=args.loop,
                                start_delay=args.start_delay, clock=args.clock)
        except ValueError as err:
            print(f"zvshape replay: error: {args.bag}: {err}", file=sys.stderr)
            return 1
        span = (messages[-1][1] - messages[0][1]) * 1e-9
        print(f"replaying {len(messages)} messages on {len(topics)} topics, {span:.2f} s of bag "
              f"at rate {args.rate:g}{' (loop)' if args.loop else ''}"
              f"{', bag time on /clock' if args.clock else ''}", file=sys.stderr)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        t0 = time.monotonic()
        node.start()
        while not node.done.is_set():
            executor.spin_once(timeout_sec=0.05)
        # let reliable/latched messages reach late readers before the publishers go
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        print(f"published {node.published} messages in {time.monotonic() - t0:.2f} s, "
              f"max lateness {node.max_lateness * 1e3:.2f} ms", file=sys.stderr)
        executor.shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
