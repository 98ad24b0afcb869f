"""Figure 4: sustained rate of the live loop-closure node over DDS on loopback.

Three processes on their own ROS_DOMAIN_ID (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST):
- `loop_closure_node` with its default parameters,
- a publisher (this script, `--publisher`) sending /odom at 100 Hz wall clock and
  /wifi/fingerprint at a rate that steps up (e.g. 2, 5, 10, ... fingerprints/s), both
  stamped with the wall clock. The fingerprints are the dense floor's scans in order
  (bench/workload.py, 65-175 APs each) and the odometry follows the simulated odometry at
  the pace of the scans, so the robot "moves" one scan spacing per fingerprint: the map
  grows and revisits exactly as in operation, compressed in time,
- this process, which counts the keyframes the node publishes on
  /wifi_loop_closure/keyframes and their latency (receive time - fingerprint stamp), and
  reads the node's status counters at the end.

A step is kept up with when >= 95 % of its fingerprints became keyframes and their p95
latency is below 1 s; the sustained rate is the highest such step (keep stepping only
while the node keeps up, plus one step). The whole run is bounded in time.

    python bench/bench_live.py [--smoke] [--rates 2 5 10 20 40] [--step-s 5]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import workload as wl

NAME = "live"
KEEP_UP_FRACTION = 0.95
MAX_LATENCY_S = 1.0
ODOM_HZ = 100.0


# --- publisher process ------------------------------------------------------------------------
def publisher_main(work_path: Path) -> int:
    import rclpy
    from nav_msgs.msg import Odometry

    from wifi_loop_closure import topics
    from wifi_loop_closure.core.types import AccessPointReading
    from wifi_loop_closure.nodes import conversions as conv
    from wifi_loop_closure.nodes import qos
    from wifi_loop_closure_msgs.msg import WifiFingerprint

    work = pickle.loads(work_path.read_bytes())
    poses = np.asarray(work["poses"], dtype=float)
    rclpy.init()
    node = rclpy.create_node("bench_live_publisher")
    odom_pub = node.create_publisher(Odometry, topics.ODOM, qos.input_qos(qos.ODOM_DEPTH))
    fp_pub = node.create_publisher(
        WifiFingerprint, topics.FINGERPRINT, qos.input_qos(qos.FINGERPRINT_DEPTH)
    )
    # messages built before the clock starts: the publisher must not be the bottleneck
    msgs = [
        conv.ROS.fingerprint(0, [AccessPointReading(b, r) for b, r in zip(*fp)], "sim", "base_link")
        for fp in work["fingerprints"]
    ]
    deadline = time.monotonic() + 60.0
    while odom_pub.get_subscription_count() == 0 or fp_pub.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            print(json.dumps({"error": "no subscriber"}), file=sys.stderr)
            return 1
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)

    def pose_at(p: float):
        k = min(int(p), len(poses) - 2)
        f = min(max(p - k, 0.0), 1.0)
        a, b = poses[k], poses[k + 1]
        dyaw = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
        return a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * dyaw

    def odom_msg(stamp: float, p: float) -> Odometry:
        x, y, yaw = pose_at(p)
        m = Odometry()
        m.header.stamp = conv.ROS.time_at(stamp)
        m.header.frame_id = "odom"
        m.child_frame_id = "base_link"
        m.pose.pose.position.x, m.pose.pose.position.y = x, y
        m.pose.pose.orientation = conv.ROS.quaternion(yaw)
        return m

    steps_out = []
    period = 1.0 / ODOM_HZ
    progress, sent, n_odom = 0.0, 0, 0
    t_prev = time.time()
    odom_pub.publish(odom_msg(t_prev, progress))
    next_tick = time.monotonic() + period
    for rate in work["rates"]:
        start_wall, start_sent = time.time(), sent
        first_stamp = last_stamp = None
        step_end = time.monotonic() + work["step_s"]
        while time.monotonic() < step_end and sent < len(msgs):
            time.sleep(max(0.0, next_tick - time.monotonic()))
            next_tick += period
            now = time.time()
            p_new = min(progress + rate * (now - t_prev), len(msgs) - 1.0)
            odom_pub.publish(odom_msg(now, p_new))
            n_odom += 1
            # scans whose place the robot passed during this tick, stamped inside it
            while sent <= p_new and sent < len(msgs):
                f = (sent - progress) / (p_new - progress) if p_new > progress else 1.0
                msg = msgs[sent]
                stamp = t_prev + min(max(f, 0.0), 1.0) * (now - t_prev)
                msg.header.stamp = conv.ROS.time_at(stamp)
                fp_pub.publish(msg)
                first_stamp = stamp if first_stamp is None else first_stamp
                last_stamp = stamp
                sent += 1
            progress, t_prev = p_new, now
        steps_out.append(
            {
                "rate": rate,
                "start": start_wall,
                "end": time.time(),
                "sent": sent - start_sent,
                "first_stamp": first_stamp,
                "last_stamp": last_stamp,
            }
        )
        if sent >= len(msgs):
            break
    # odometry goes on for a moment so the last fingerprints are covered
    for _ in range(int(ODOM_HZ)):
        time.sleep(period)
        odom_pub.publish(odom_msg(time.time(), progress))
        n_odom += 1
    print(
        json.dumps({"steps": steps_out, "odom_sent": n_odom, "fingerprints_sent": sent}),
        file=sys.stderr,
    )
    node.destroy_node()
    rclpy.shutdown()
    return 0


# --- main process -------------------------------------------------------------------------------
def _workload(sim_duration_s: float, n: int) -> dict:
    stream = wl.LapStream(wl.load_run(wl.dense_config(sim_duration_s)))
    poses, fps = [], []
    for kf, _ in stream.keyframes(n):
        poses.append(kf.pose.as_array())
        fps.append((kf.fingerprint.bssids, kf.fingerprint.rssi.tolist()))
    return {"poses": poses, "fingerprints": fps}


def _analyse(steps: list[dict], recv: list[tuple[float, float]]) -> list[dict]:
    stamps = np.array([s for s, _ in recv]) if recv else np.zeros(0)
    lat = np.array([r - s for s, r in recv]) if recv else np.zeros(0)
    out = []
    for st in steps:
        if st["first_stamp"] is None:
            sel = np.zeros(len(stamps), bool)
        else:  # the fingerprints sent in this step, by stamp (ns resolution on the wire)
            sel = (stamps >= st["first_stamp"] - 1e-6) & (stamps <= st["last_stamp"] + 1e-6)
        got = int(sel.sum())
        dur = st["end"] - st["start"]
        lat_s = lat[sel]
        row = {
            "rate": st["rate"],
            "sent": st["sent"],
            "keyframes": got,
            "duration_s": dur,
            "sent_per_s": st["sent"] / dur if dur > 0 else 0.0,
            "processed_per_s": got / dur if dur > 0 else 0.0,
            "latency_median_s": float(np.median(lat_s)) if got else None,
            "latency_p95_s": float(np.percentile(lat_s, 95)) if got else None,
        }
        row["kept_up"] = bool(
            st["sent"] > 0
            and got >= KEEP_UP_FRACTION * st["sent"]
            and row["latency_p95_s"] is not None
            and row["latency_p95_s"] < MAX_LATENCY_S
        )
        out.append(row)
    return out


def run(
    rates: Sequence[float], step_s: float, sim_duration_s: float, domain: int, timeout_s: float
) -> dict:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from wifi_loop_closure import topics
    from wifi_loop_closure.core.messages import stamp_seconds
    from wifi_loop_closure.nodes import qos
    from wifi_loop_closure_msgs.msg import Keyframe as KeyframeMsg

    n = int(sum(r * step_s for r in rates) * 1.05) + 10
    work = _workload(sim_duration_s, n)
    work.update(rates=list(rates), step_s=step_s)
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONUNBUFFERED="1",
    )
    recv: list[tuple[float, float]] = []
    status: dict = {}
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="wlc_live_") as tmp:
        work_path = Path(tmp) / "work.pkl"
        work_path.write_bytes(pickle.dumps(work))
        node_log = open(Path(tmp) / "node.log", "w+")
        node = subprocess.Popen(
            [sys.executable, "-m", "wifi_loop_closure.nodes.loop_closure_node"],
            env=env,
            stdout=node_log,
            stderr=subprocess.STDOUT,
        )
        pub = None
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            listener = rclpy.create_node("bench_live_listener", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(listener)
            listener.create_subscription(
                KeyframeMsg,
                topics.KEYFRAMES,
                lambda m: recv.append((stamp_seconds(m.header.stamp), time.time())),
                qos.history_qos(),
            )
            listener.create_subscription(
                String,
                topics.LOOP_STATUS,
                lambda m: status.update(json.loads(m.data)),
                qos.latched_qos(),
            )
            deadline = time.monotonic() + 60.0
            while not status and time.monotonic() < deadline and node.poll() is None:
                ex.spin_once(timeout_sec=0.05)
            if not status:
                raise RuntimeError("the loop-closure node did not come up")
            pub = subprocess.Popen(
                [sys.executable, __file__, "--publisher", str(work_path)],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            deadline = time.monotonic() + timeout_s
            while pub.poll() is None and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.02)
            if pub.poll() is None:
                pub.kill()
            _, err = pub.communicate()
            if pub.returncode != 0:
                raise RuntimeError(f"publisher failed: {err[-2000:]}")
            sent = json.loads(err.strip().splitlines()[-1])
            # drain: the node may still be working through a backlog (bounded)
            drain_end = time.monotonic() + min(10.0, timeout_s)
            last_n, quiet_since = len(recv), time.monotonic()
            while time.monotonic() < drain_end:
                ex.spin_once(timeout_sec=0.05)
                if len(recv) != last_n:
                    last_n, quiet_since = len(recv), time.monotonic()
                elif time.monotonic() - quiet_since > 2.0:
                    break
            t_status = time.monotonic()
            while time.monotonic() - t_status < 1.5:  # one more status message
                ex.spin_once(timeout_sec=0.05)
            listener.destroy_node()
            ex.shutdown()
        finally:
            rclpy.shutdown(context=ctx)
            if pub is not None and pub.poll() is None:
                pub.kill()
            code = wl.stop_process(node, 20)
            node_log.seek(0)
            log_tail = node_log.read()[-3000:]
            node_log.close()
    steps = _analyse(sent["steps"], recv)
    kept = [s["rate"] for s in steps if s["kept_up"]]
    # sustained: the highest rate up to which every step kept up
    sustained = 0.0
    for s in steps:
        if not s["kept_up"]:
            break
        sustained = s["rate"]
    return {
        "figure": 4,
        "name": NAME,
        "config": {
            "rates": list(rates),
            "step_s": step_s,
            "odom_hz": ODOM_HZ,
            "sim_duration_s": sim_duration_s,
            "domain_id": domain,
            "keep_up_fraction": KEEP_UP_FRACTION,
            "max_latency_s": MAX_LATENCY_S,
        },
        "steps": steps,
        "sustained_fingerprints_per_s": sustained,
        "kept_up_rates": kept,
        "max_processed_per_s": max((s["processed_per_s"] for s in steps), default=0.0),
        "keyframes_received": len(recv),
        "fingerprints_sent": sent["fingerprints_sent"],
        "odom_sent": sent["odom_sent"],
        "node_status": status.get("counters", status),
        "node_exit_code": code,
        "node_log_tail": log_tail if code != 0 else "",
        "wall_s": time.perf_counter() - started,
    }


def report(res: dict) -> None:
    rows = [
        [
            s["rate"],
            s["sent"],
            s["keyframes"],
            s["processed_per_s"],
            s["latency_median_s"],
            s["latency_p95_s"],
            "yes" if s["kept_up"] else "no",
        ]
        for s in res["steps"]
    ]
    wl.print_table(
        f"Figure 4: live loop-closure node, odometry at {ODOM_HZ:.0f} Hz; sustained "
        f"{res['sustained_fingerprints_per_s']:g} fingerprints/s",
        ["fp/s", "sent", "keyframes", "processed/s", "lat med (s)", "lat p95 (s)", "kept up"],
        rows,
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--smoke", action="store_true", help="two short steps, ~15 s")
    ap.add_argument("--rates", type=float, nargs="+")
    ap.add_argument("--step-s", type=float)
    ap.add_argument(
        "--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", 1 + os.getpid() % 100))
    )
    ap.add_argument("--publisher", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=None, help="JSON folder (bench/results)")
    args = ap.parse_args(argv)
    if args.publisher:
        return publisher_main(args.publisher)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if args.smoke:
        kw = dict(rates=[5.0, 20.0], step_s=1.5, sim_duration_s=240.0, timeout_s=30.0)
    else:
        kw = dict(
            rates=[
                2.0,
                5.0,
                10.0,
                20.0,
                40.0,
                60.0,
                80.0,
                100.0,
                125.0,
                150.0,
                200.0,
                250.0,
                300.0,
            ],
            step_s=5.0,
            sim_duration_s=3600.0,
            timeout_s=150.0,
        )
    if args.rates:
        kw["rates"] = args.rates
    if args.step_s:
        kw["step_s"] = args.step_s
    res = run(domain=args.domain_id, **kw)
    res["smoke"] = args.smoke
    report(res)
    print(f"wrote {wl.write_json(NAME, res, args.out)}")
    return 0 if res["node_exit_code"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
