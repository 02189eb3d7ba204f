"""Start the node suite (shaper, player, rig simulator, evaluator, recorder) and wait.

Ctrl-C stops every node (SIGINT, then SIGKILL after a grace period); bags in progress
are closed by the recorder. On a ROS install, ``ros2 launch zvshape_ros rig.launch.py``
does the same.
"""

import os
import time

from zvshape_ros import rosenv
from zvshape_ros.nodes.launcher import NODES, Suite, rig_overrides


def add_arguments(parser):
    parser.add_argument("--rig", default="measured",
                        help="rig config: measured, table4, ideal or a YAML path (default measured)")
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--bag-root", default="bags/runs", help="folder for the run bags")
    parser.add_argument("--nodes", nargs="+", choices=NODES, default=list(NODES),
                        help="start only these nodes (e.g. leave out rig_simulator on a real rig)")
    parser.add_argument("--domain", type=int, default=None,
                        help="ROS_DOMAIN_ID (default: a free one claimed for this run)")


def run(args):
    if args.domain is None:
        domain = rosenv.claim_domain()
    else:
        domain = args.domain
        os.environ["ROS_DOMAIN_ID"] = str(domain)
    suite = Suite(rig_overrides(args.rig, args.clock, args.bag_root), nodes=args.nodes).start()
    print(f"zvshape: started {', '.join(args.nodes)} on ROS_DOMAIN_ID={domain}; Ctrl-C stops them",
          flush=True)
    try:
        while not suite.dead():
            time.sleep(0.2)
        print(f"zvshape: node(s) exited: {suite.dead()}; stopping the others")
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        suite.stop()
