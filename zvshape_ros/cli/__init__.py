"""zvshape: design shaped moves, reproduce the paper, run the rig, analyse bags.

Each verb lives in its own module under ``zvshape_ros.cli`` with ``add_arguments(parser)``
and ``run(args) -> int``; the module docstring is the verb's help. Verbs are imported only
when used: ``zvshape --help`` imports none of them, ``zvshape plan`` only plan's, and
pays for neither rclpy nor the other verbs' libraries (``bench/bench_cli.py``).
"""

import argparse
import importlib
import sys

# verb -> (module, one-line help, needs a ROS graph)
VERBS = {
    "plan": ("zvshape_ros.cli.plan", "design one command and print its metrics", False),
    "compare": ("zvshape_ros.cli.compare", "reproduce the paper's Section 4 tables", False),
    "demo": ("zvshape_ros.cli.demo", "run the paper's two experiments on the simulated rig", True),
    "launch": ("zvshape_ros.cli.launch", "start the node suite (shaper, player, rig, ...)", True),
    "analyze": ("zvshape_ros.cli.analyze", "analyse recorded bags", False),
    "replay": ("zvshape_ros.cli.replay", "republish a bag to a live graph", True),
    "identify": ("zvshape_ros.cli.identify", "identify f_d and zeta from a bag or the rig", False),
    "shape": ("zvshape_ros.cli.shape", "shape a trajectory file (YAML/JSON) and plot it", False),
}


def _chosen_verb(argv):
    """The verb named on the command line (the first word that is not an option), or None."""
    words = list(sys.argv[1:] if argv is None else argv)
    skip = False
    for w in words:
        if skip:
            skip = False
        elif w in ("--network", "--namespace"):   # the global options that take a value
            skip = True
        elif not w.startswith("-"):
            return w if w in VERBS else None
        elif w == "--":
            return None
    return None


def build_parser(verb=None):
    """The parser; only ``verb``'s module is imported (and its arguments added).

    ``zvshape --help`` lists the verbs from ``VERBS`` alone, so it imports no verb module
    (none of numpy, the shaping library, rclpy); ``zvshape plan ...`` imports plan's only.
    """
    parser = argparse.ArgumentParser(prog="zvshape", description=__doc__.splitlines()[0])
    parser.add_argument("--network", choices=("loopback", "rig"), default=None,
                        help="DDS network: loopback (default) or rig (deliberately open "
                             "discovery to the rig network; same as ZVSHAPE_NETWORK=rig)")
    parser.add_argument("--namespace", dest="global_namespace", metavar="NS", default=None,
                        help="the suite's namespace, for every verb that takes --namespace "
                             "(its own --namespace wins)")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    for name, (modname, summary, ros) in VERBS.items():
        if name != verb:
            sub.add_parser(name, help=summary)  # listed; never parsed (another verb is)
            continue
        try:
            module = importlib.import_module(modname)
        except ModuleNotFoundError as err:
            if err.name != modname:
                raise
            continue
        p = sub.add_parser(name, help=summary, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_module=module, _ros=ros)
    return parser


def main(argv=None):
    from zvshape_ros import rosenv

    parser = build_parser(_chosen_verb(argv))
    args = parser.parse_args(argv)
    if args.global_namespace is not None and getattr(args, "namespace", "") is None:
        from zvshape_ros.cli.analyze import namespace_arg
        try:
            args.namespace = namespace_arg(args.global_namespace)
        except argparse.ArgumentTypeError as err:
            parser.error(f"--namespace: {err}")
    rosenv.apply(network=args.network)
    rosenv.use_service_profile()
    return args._module.run(args)


if __name__ == "__main__":
    sys.exit(main())
