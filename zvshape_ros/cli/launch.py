"""Start the node suite (shaper, player, rig simulator, evaluator, recorder) and wait.

A node that exits is started again after a second (``--no-respawn`` stops the suite
instead). Ctrl-C or SIGTERM stops every node with SIGINT: a move in progress is brought
to rest with the player's stop ramp, its goal answered and its bag closed, within 3 s;
SIGKILL follows after a grace period. On a ROS install, ``ros2 launch zvshape_ros
rig.launch.py`` does the same.
"""

import os
import signal
import sys
import time

from zvshape_ros import names, rosenv
from zvshape_ros.cli.analyze import add_namespace_argument
from zvshape_ros.suite.launcher import NODES, Suite, check_parameters, run_parameters
from zvshape_ros.nodes.parameters import ConfigError


def add_arguments(parser):
    parser.add_argument("--rig", default="measured",
                        help="rig config: measured, table4, ideal or a YAML path (default measured)")
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--bag-root", default="bags/runs", help="folder for the run bags")
    parser.add_argument("--nodes", nargs="+", choices=NODES, default=list(NODES),
                        help="start only these nodes (e.g. leave out rig_simulator on a real rig)")
    parser.add_argument("--domain", type=int, default=None,
                        help="ROS_DOMAIN_ID (default: a free one claimed for this run)")
    add_namespace_argument(parser, "put the suite in this namespace (e.g. crane_a; default "
                                   f"{names.DEFAULT_NAMESPACE}): several suites, one per rig, "
                                   "then share a graph")
    parser.add_argument("--no-respawn", dest="respawn", action="store_false",
                        help="stop the suite when a node exits (default: start it again)")
    parser.add_argument("--view", action="store_true",
                        help="also start the live view (Foxglove WebSocket on 127.0.0.1; the "
                             "viewer prints its address)")
    parser.add_argument("--view-port", type=int, default=8765,
                        help="port of the live view (default 8765; 0 = a free one)")


def run(args):
    overrides = run_parameters(args.rig, args.clock, args.bag_root)
    nodes = list(args.nodes)
    if args.view:
        nodes.append("viewer")
        overrides.setdefault("viewer", {})["port"] = args.view_port
    try:
        # what a node would stop with is refused before any starts (else it is respawned
        # forever beside the others)
        check_parameters({name: overrides[name] for name in nodes if name in overrides})
    except ConfigError as err:
        print(f"zvshape launch: error: {err}", file=sys.stderr, flush=True)
        return 2
    if args.domain is None:
        domain = rosenv.claim_domain()
    else:
        domain = args.domain
        os.environ["ROS_DOMAIN_ID"] = str(domain)
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    # SIGINT explicitly too: a process started in the background by a script inherits
    # SIGINT ignored, and Python then leaves it ignored (the suite would not stop)
    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)
    suite = Suite(overrides, nodes=nodes, respawn=args.respawn, namespace=args.namespace).start()
    print(f"zvshape: started {', '.join(nodes)} in {suite.namespace} on ROS_DOMAIN_ID={domain}"
          f"{' (respawned when they exit)' if args.respawn else ''}; Ctrl-C stops them",
          flush=True)
    try:
        while True:
            dead = suite.watch(lambda text: print(text, flush=True))
            if dead:
                print(f"zvshape: node(s) exited: {dead}; stopping the others", flush=True)
                return 1
            time.sleep(0.2)
    except KeyboardInterrupt:
        return 0
    finally:
        suite.stop()
