"""Republish a recorded bag to the live ROS graph with its original timing (like ros2 bag play).

The recorded CDR bytes are published unchanged (header stamps stay the recorded ones), on
the QoS the bag's offered_qos_profiles give, spaced by the bag's log times / --rate.
The graph is the environment's: ROS_DOMAIN_ID as set, DDS on loopback unless
--network rig. A live evaluator (zvshape launch --nodes evaluator) consumes the suite's
gyro and move_event topics from it and publishes its own report.

Topics are published under the names the bag holds (/zvshape/gyro, /crane_a/gyro).
--namespace NS republishes the suite's topics under NS instead (a bag recorded under
/zvshape feeds a suite launched with --namespace other: /other/gyro, ...); topics of the
bag that are not the suite's keep their names. The suite read from the bag is
--from-namespace, by default the one under NS if the bag holds it, else the bag's only
suite. A relative name in --topics/--exclude (gyro, move_event) is the suite's topic in
the bag, whatever its namespace.

Examples:
  zvshape replay bags/examples/ideal_proposed
  zvshape replay run.mcap --topics gyro move_event --rate 2 --loop
  zvshape replay plant.mcap --namespace crane_b --exclude report
  zvshape replay bags/examples/ideal_proposed --namespace other    # /zvshape/... -> /other/...
  zvshape replay plant.mcap --from-namespace crane_a --namespace crane_c
"""

import sys
import time
import typing

from zvshape_ros import names
from zvshape_ros.cli.analyze import add_namespace_argument, namespace_arg, positive_float


def add_arguments(parser):
    parser.add_argument("bag", metavar="BAG", help="rosbag2 folder or .mcap file")
    parser.add_argument("--rate", type=positive_float, default=1.0,
                        help="speed factor (default 1: original timing)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                        help="replay only these topics (default all)")
    parser.add_argument("--exclude", nargs="+", metavar="TOPIC", default=(),
                        help="topics not to replay (e.g. report when a live evaluator runs)")
    add_namespace_argument(parser, "republish the suite's topics under this namespace (e.g. "
                                   "other: /zvshape/gyro goes out as /other/gyro); default: "
                                   "the names in the bag")
    parser.add_argument("--from-namespace", metavar="NS", default=None, type=namespace_arg,
                        help="the suite to read from the bag (its namespace there); default: "
                             "--namespace if the bag holds that suite, else the bag's only one")
    parser.add_argument("--loop", action="store_true", help="start again at the end (Ctrl-C stops)")
    parser.add_argument("--start-delay", type=float, default=1.0,
                        help="wait after creating the publishers so subscribers match [s] (default 1)")
    parser.add_argument("--clock", action="store_true",
                        help="publish the bag's log time on /clock, for nodes run with "
                             "use_sim_time:=true (as ros2 bag play --clock)")


def load_messages(path, topics=None, exclude=(), namespace=None):
    """``(topics, messages, warnings)`` for the replayer, the topics under their bag names.

    Relative names in ``topics`` and ``exclude`` are the suite's topics, resolved within
    its namespace in the bag (``namespace``, or the only one the bag holds); with
    ``namespace`` and no ``topics``, the suite's topics under it are replayed.

    Raises
    ------
    zvshape_ros.bag.errors.BagError
        Unreadable bag, an unknown topic in ``topics`` (the message lists the bag's), or
        relative names in a bag holding several suites without ``namespace``.
    """
    replay = load_replay(path, topics, exclude, from_namespace=namespace)
    return replay.topics, replay.messages, replay.warnings


class Replay(typing.NamedTuple):
    """What :func:`load_replay` read: ``topics`` (bag topic -> (msgtype, rosbags Qos or
    None)), ``messages`` (``(bag topic, log time [ns], bytes)`` in log-time order),
    ``warnings`` (str), ``remap`` (bag topic -> the name to publish it under, for each
    topic that moves to another namespace)."""
    topics: dict
    messages: list
    warnings: list
    remap: dict


def load_replay(path, topics=None, exclude=(), from_namespace=None, namespace=None):
    """Read a bag for ``zvshape replay``: the topics chosen, their messages, and where the
    suite's topics are published when ``namespace`` moves them.

    Parameters
    ----------
    path : str or Path
        rosbag2 folder or .mcap file.
    topics, exclude : list of str, optional
        Topics to replay (default all) and not to; relative names are the suite's.
    from_namespace : str, optional
        The suite to read when the bag holds several; with no ``topics``, only its topics
        are replayed.
    namespace : str, optional
        Republish the suite's topics under this namespace (their names relative to the
        suite's namespace in the bag, resolved in this one). Without ``from_namespace``
        the suite read is the one under ``namespace`` if the bag holds it, else the bag's
        only one.

    Raises
    ------
    zvshape_ros.bag.errors.BagError
        As :func:`load_messages`; also ``namespace`` given when no topic to replay is one of
        the suite's, or for a bag of several suites, none of them under ``namespace`` and
        no ``from_namespace``.
    """
    import warnings

    from zvshape_ros.bag.errors import BagError
    from zvshape_ros.bag.reader import open_bag
    from zvshape_ros.bag.run import recorded_namespace, resolve_topics
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        bag = open_bag(path)
    target = None if namespace is None else names.namespace(namespace)
    source = from_namespace
    if target is not None and source is None:
        found = names.namespaces_in(bag.topics)
        if target in found:
            source = target
        elif len(found) == 1:
            source = found[0]
        elif found:
            raise BagError(f"{path}: the bag holds the topics of {len(found)} suites, under the "
                           f"namespaces {', '.join(found)}: choose the one to republish under "
                           f"{target} (--from-namespace {found[0].lstrip('/')})")
    given = list(topics or ()) + list(exclude)
    ns, resolved = resolve_topics(bag.topics, given, recorded_namespace(bag, source), str(path))
    topics, exclude = (resolved[:len(topics)] if topics else None), resolved[len(topics or ()):]
    if topics is None and source is not None:
        topics = [t for t in bag.topics if (names.split(t) or ("",))[0] == ns]
    sel = [t for t in (topics or bag.topics) if t not in set(exclude)]
    remap = {} if target is None else retarget(sel, ns, target)
    if target is not None and not remap and ns != target:
        raise BagError(f"{path}: none of the topics to replay ({', '.join(sel) or 'none'}) is one "
                       f"of the suite's: nothing to republish under {target}")
    qos = {topic: profiles[0] for topic, profiles in bag.offered_qos.items() if profiles}
    messages = [(topic, t, raw) for topic, _, t, raw in bag.raw_messages(sel)]
    return Replay({t: (bag.topics[t][0], qos.get(t)) for t in sel}, messages,
                  [str(w) for w in bag.warnings], remap)


def retarget(topics, source, target):
    """``{topic: new name}`` for each of ``topics`` that is one of the suite's under the
    namespace ``source``: the same relative name under ``target``. Others keep theirs.

    Examples
    --------
    >>> retarget(["/zvshape/gyro", "/zvshape/move_event", "/imu"], "/zvshape", "/other")
    {'/zvshape/gyro': '/other/gyro', '/zvshape/move_event': '/other/move_event'}
    """
    out = {}
    for topic in topics:
        hit = names.split(topic)
        if hit is not None and hit[0] == source and source != target:
            out[topic] = names.resolve(hit[1], target)
    return out


def run(args):
    from zvshape_ros.bag.errors import BagError

    try:
        topics, messages, warns, remap = load_replay(args.bag, args.topics, args.exclude,
                                                     args.from_namespace, args.namespace)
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

    from zvshape_ros.suite.replayer import ReplayerNode

    rclpy.init()
    node = None
    try:
        try:
            node = ReplayerNode(topics, messages, rate=args.rate, loop=args.loop,
                                start_delay=args.start_delay, clock=args.clock, remap=remap,
                                namespace=args.namespace)
        except ValueError as err:
            print(f"zvshape replay: error: {args.bag}: {err}", file=sys.stderr)
            return 1
        span = (messages[-1][1] - messages[0][1]) * 1e-9
        print(f"replaying {len(messages)} messages on {len(topics)} topics, {span:.2f} s of bag "
              f"at rate {args.rate:g}{' (loop)' if args.loop else ''}"
              f"{', bag time on /clock' if args.clock else ''}"
              f"{f', the suite under {args.namespace}' if remap else ''}", file=sys.stderr)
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
