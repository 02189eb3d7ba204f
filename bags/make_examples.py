#!/usr/bin/env python3
"""Record the example bags of ``bags/examples/`` with the real node suite.

Each example starts the whole suite (shaper, player, rig simulator, evaluator, recorder)
on a fresh ROS domain, on loopback, sends one ``ExecuteMove`` goal, and lets the recorder
write its bag. The recorder writes uncompressed MCAP (about 3.4 MB per 5 s run); the bag
is then rewritten with zstd-compressed MCAP chunks (what ``ros2 bag record
--storage-preset-profile zstd_fast`` gives), same records, same channels, same metadata,
keeping only the topics listed in ``KEEP``. ``metadata.yaml`` is kept as written by the
recorder except for the topic list and counts.

Run from the repository root::

    env -u _ROS_WHEELS_BOOTSTRAP_COMPLETE nice -n 19 .venv/bin/python bags/make_examples.py
"""

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import yaml

from zvshape_ros import names

HERE = Path(__file__).resolve().parent
# (bag name, rig config, method, distance [m], t_f [s], settle [s]); what each shows is in README.md
EXAMPLES = (
    ("ideal_proposed", "ideal", "proposed", 0.16, 0.76, 3.0),
    ("measured_unshaped", "measured", "unshaped", 0.16, 0.76, 4.0),
    ("table4_zv", "table4", "zv", 0.16, 0.76, 4.0),
)
# the analysis needs gyro, carriage, setpoints and the per-move messages; the evaluator's
# theta is left out to keep a clone small (resolved in the suite's default namespace)
KEEP = tuple(names.resolve(t) for t in (
    names.GYRO_TOPIC, names.CARRIAGE_TOPIC, names.SETPOINT_TOPIC, names.EVENT_TOPIC,
    names.REPORT_TOPIC, names.PLAN_TOPIC, names.TRUTH_TOPIC, names.RIG_STATS_TOPIC))


def record(rig, method, distance, duration, settle, root, log_dir):
    """Run one move on the suite; return the bag folder the recorder wrote."""
    from zvshape_ros import rosenv
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters

    domain = rosenv.claim_domain()
    overrides = run_parameters(rig, "lockstep", root)
    overrides["rig_simulator"]["publish_truth"] = True
    suite = Suite(overrides, log_dir=log_dir).start()
    try:
        with MoveClient("zvshape_make_examples") as client:
            missing = client.wait_ready(60.0)
            if missing:
                raise RuntimeError(f"{missing} (logs in {log_dir})")
            result = client.execute(method=method, distance=distance, duration=duration,
                                    settle_time=settle)
    finally:
        suite.stop()
        rosenv.release_domain(domain)
    if not result.success:
        raise RuntimeError(f"{rig}/{method}: move failed: {result.message}")
    return Path(result.bag_path)


def stream_gaps(bag):
    """'' if the bag's gyro stream has no gap, else the analysis' warning text."""
    from zvshape_ros.analysis.analyze import analyze_bag, stream_gap_warnings
    from zvshape_ros.bag.run import load_run
    run = load_run(bag)
    text = "; ".join(stream_gap_warnings(run, run.resolved["gyro"]))
    for m in analyze_bag(bag).moves:  # and the evaluator must have had every sample too
        if m.live is None or m.fields is None or m.fields["gyro_samples"] != m.live["gyro_samples"]:
            text += (f"; move {m.move_id}: live report used "
                     f"{m.live and m.live['gyro_samples']} gyro samples, the bag has "
                     f"{m.fields and m.fields['gyro_samples']}")
    return text.strip("; ")


def compact(src, dst, keep=KEEP):
    """Rewrite bag ``src`` into ``dst`` with zstd MCAP chunks and only the ``keep`` topics."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    dst.mkdir(parents=True)
    meta = yaml.safe_load((src / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    for rel in info["relative_file_paths"]:
        with open(src / rel, "rb") as fin, open(dst / rel, "wb") as fout:
            reader = make_reader(fin)
            writer = Writer(fout, compression=CompressionType.ZSTD)
            writer.start(profile="ros2", library="zvshape_ros bags/make_examples.py")
            schemas, channels, count = {}, {}, 0
            for schema, channel, message in reader.iter_messages():
                if channel.topic not in keep:
                    continue
                if schema.id not in schemas:
                    schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
                if channel.id not in channels:
                    channels[channel.id] = writer.register_channel(
                        channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata)
                writer.add_message(channels[channel.id], message.log_time, message.data,
                                   message.publish_time, message.sequence)
                count += 1
            writer.finish()
    topics = [t for t in info["topics_with_message_count"] if t["topic_metadata"]["name"] in keep]
    info["topics_with_message_count"] = topics
    info["message_count"] = sum(t["message_count"] for t in topics)
    for f in info.get("files", []):
        f["message_count"] = info["message_count"]
    (dst / "metadata.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    return dst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "examples", help="target folder")
    ap.add_argument("--only", nargs="*", help="names of the examples to make (default all)")
    ap.add_argument("--attempts", type=int, default=6, help="recordings tried per example")
    args = ap.parse_args(argv)
    from zvshape_ros import rosenv
    rosenv.apply()
    work = Path(tempfile.mkdtemp(prefix="zvshape-examples-"))
    args.out.mkdir(parents=True, exist_ok=True)
    for name, rig, method, distance, duration, settle in EXAMPLES:
        if args.only and name not in args.only:
            continue
        t0 = time.monotonic()
        for attempt in range(args.attempts):
            try:
                raw = record(rig, method, distance, duration, settle, work / "raw",
                             work / "logs" / f"{name}-{attempt}")
            except RuntimeError as err:
                print(f"{name}: attempt {attempt + 1}: {err}", flush=True)
                continue
            # an example must hold every gyro sample the live evaluator used: on a loaded
            # machine the recorder can lose messages (seen: 1677 of 4300 recorded)
            gaps = stream_gaps(raw)
            if not gaps:
                break
            print(f"{name}: attempt {attempt + 1}: {gaps}; recording again", flush=True)
        else:
            raise SystemExit(f"{name}: no clean recording in {args.attempts} attempts")
        target = args.out / name
        if target.exists():
            shutil.rmtree(target)
        compact(raw, target)
        size = sum(f.stat().st_size for f in target.iterdir())
        print(f"{name}: {rig} rig, {method}; {raw.name} -> {target} ({size / 1e3:.0f} kB, "
              f"{time.monotonic() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
