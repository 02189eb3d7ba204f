"""The user's client in the two-host tests: runs inside a namespace ("host"), executes the
moves given as JSON on the command line, one after another, and prints one JSON line per
move (and ``progress`` lines as a move passes the fractions asked for), so the test can
act on the link at a known point of a move.

    python twohost_client.py '[{"distance": 0.16, "duration": 0.76}]' [--marks 0.5]
"""

import argparse
import json
import sys
import time


def result_dict(result, took):
    stats = result.setpoint_stats
    return {"success": bool(result.success), "message": result.message,
            "move_id": int(result.move_id), "bag_path": result.bag_path,
            "residual_amplitude": float(result.residual_amplitude),
            "residual_peak": float(result.residual_peak),
            "peak_transient": float(result.peak_transient),
            "report_message": result.report.message,
            "stats": {k: getattr(stats, k) for k in (
                "planned", "sent", "late", "missed", "received", "missing", "mean_period",
                "p99_period_error", "max_lateness")},
            "took": took}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("moves")
    parser.add_argument("--marks", type=float, nargs="*", default=[])
    parser.add_argument("--ready", type=float, default=60.0)
    args = parser.parse_args()
    from zvshape_ros.suite.client import MoveClient

    with MoveClient(f"twohost_client_{int(time.time() * 1e3) % 100000}") as client:
        missing = client.wait_ready(args.ready)
        if missing:
            print(json.dumps({"error": missing}), flush=True)
            return 1
        print(json.dumps({"ready": True}), flush=True)
        for k, move in enumerate(json.loads(args.moves)):
            marks = sorted(args.marks)

            def on_feedback(msg, k=k):
                while marks and msg.feedback.progress >= marks[0]:
                    print(json.dumps({"move": k, "progress": marks.pop(0)}), flush=True)

            goal = client.ExecuteMove.Goal()
            for key, value in move.items():
                target = goal if key in ("settle_time", "skip_recording", "bag_name") else goal.move
                setattr(target, key, value)
            t0 = time.monotonic()
            handle = client.wait(client.action.send_goal_async(goal, feedback_callback=on_feedback),
                                 30.0, "goal")
            if not handle.accepted:
                print(json.dumps({"move": k, "error": "rejected"}), flush=True)
                continue
            response = client.wait(handle.get_result_async(), 120.0, "result")
            out = result_dict(response.result, time.monotonic() - t0)
            out.update(move=k, status=int(response.status))
            print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
