"""Republish a recorded bag to the live ROS graph with its original timing (like ros2 bag play).

The recorded CDR bytes are published unchanged (header stamps stay the recorded ones), on
the QoS the bag's offered_qos_profiles give, spaced by the bag's log times / --rate.
The graph is the environment's: ROS_DOMAIN_ID as set, DDS on loopback unless
--network rig. A live evaluator (zvshape launch --nodes evaluator) consumes the suite's
gyro and move_event topics from it and publishes its own report.

Topics are published under the names the bag holds (/zvshape/gyro, /crane_a/gyro). A
relative name in --topics/--exclude (gyro, move_event) is the suite's topic in the bag,
whatever its namespace; --namespace NS replays only that suite's topics (a bag holding
several suites needs it for relative names).

Examples:
  zvshape replay bags/examples/ideal_proposed
  zvshape replay run.mcap --topics gyro move_event --rate 2 --loop
  zvshape replay plant.mcap --namespace crane_b --exclude report
"""

import sys
import time

from zvshape_ros import names
from zvshape_ros.cli.analyze import add_namespace_argument, positive_float


def add_arguments(parser):
    parser.add_argument("bag", metavar="BAG", help="rosbag2 folder or .mcap file")
    parser.add_argument("--rate", type=positive_float, default=1.0,
                        help="speed factor (default 1: original timing)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                        help="replay only these topics (default all)")
    parser.add_argument("--exclude", nargs="+", metavar="TOPIC", default=(),
                        help="topics not to replay (e.g. report when a live evaluator runs)")
    add_namespace_argument(parser, "replay only the suite under this namespace (e.g. crane_a)")
    parser.add_argument("--loop", action="store_true", help="start again at the end (Ctrl-C stops)")
    parser.add_argument("--start-delay", type=float, default=1.0,
                        help="wait after creating the publishers so subscribers match [s] (default 1)")
    parser.add_argument("--clock", action="store_true",
                        help="publish the bag's log time on /clock, for nodes run with "
                             "use_sim_time:=true (as ros2 bag play --clock)")


def load_messages(path, topics=None, exclude=(), namespace=None):
    """``(topics, messages, warnings)`` for the replayer.

    Relative names in ``topics`` and ``exclude`` are the suite's topics, resolved within
    its namespace in the bag (``namespace``, or the only one the bag holds); with
    ``namespace`` and no ``topics``, the suite's topics under it are replayed.

    Raises
    ------
    zvshape_ros.bag.errors.BagError
        Unreadable bag, an unknown topic in ``topics`` (the message lists the bag's), or
        relative names in a bag holding several suites without ``namespace``.
    """
    import warnings

    from zvshape_ros.bag.reader import open_bag
    from zvshape_ros.bag.run import recorded_namespace, resolve_topics
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        bag = open_bag(path)
    given = list(topics or ()) + list(exclude)
    ns, resolved = resolve_topics(bag.topics, given, recorded_namespace(bag, namespace),
                                  str(path))
    topics, exclude = (resolved[:len(topics)] if topics else None), resolved[len(topics or ()):]
    if topics is None and namespace is not None:
        topics = [t for t in bag.topics if (names.split(t) or ("",))[0] == ns]
    sel = [t for t in (topics or bag.topics) if t not in set(exclude)]
    qos = {topic: profiles[0] for topic, profiles in bag.offered_qos.items() if profiles}
    messages = [(topic, t, raw) for topic, _, t, raw in bag.raw_messages(sel)]
    return ({t: (bag.topics[t][0], qos.get(t)) for t in sel}, messages,
            [str(w) for w in bag.warnings])


def run(args):
    from zvshape_ros.bag.errors import BagError

    try:
        topics, messages, warns = load_messages(args.bag, args.topics, args.exclude,
                                                args.namespace)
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
