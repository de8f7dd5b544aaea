"""ROS operations benchmark (``make bench``, after the method benchmark): request bursts, re-plan
switches, large polygons.

**burst**: starts the sensing node as users run it (a separate process, ``--params-file
config/params.yaml``) on a free ROS domain with discovery limited to this machine,
gives it a trajectory (a 25-pose circle of radius 100 m, latched, with the plan's
parameters on ``plan_parameters``), then publishes ``--burst`` requests as fast as
one reliable publisher can (history KEEP_ALL) and collects the answers (reliable,
KEEP_ALL). Prints, per request kind: requests sent, answered, answered more than
once, lost, answers per second (answers / time from the first request to the last
answer) and the p50 / p99 latency (answer received - request published).

**replan**: for a few input changes of the reference scenario, the old plan is continued at a
switch time t_s (``fixed_start_m = p_old(t_s)``, warm start = the old loop from t_s) as the planner
node does: the objective of the cold start, of the warm start and of the plan returned (the better
one), against an unpinned cold plan (what a discontinuous switch could reach), with the gap at
t_s and the largest step over the speed limit's step.

**region**: the sensing node as in burst answers a localization request every 20 ms while 1000-vertex
regions arrive on ``sensing_regions`` (one a second): the latency of the answers to the requests sent around
each arrival (CONTRACT: answers go on; issue 22: within 0.2 s), against the others.

**polygons**: validation and planning times of the reference scenario with its disc replaced by
polygons of 4 to 1000 vertices, and the Omega discs before and after pruning.

``--source DIR`` runs the sensing node and the polygon timings from another checkout (e.g.
``git archive main | tar -x -C /tmp/main``) to measure the code before a change; the client is
always this checkout's. ``--parts`` picks the parts. Results also go to ``bench/results_ros.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from uav_isac_ros.nodes.domain import free_domain_id, isolated_env  # noqa: E402


def start_sensing(source: Path, env: dict, log: Path) -> subprocess.Popen:
    code = f"import sys; sys.path.insert(0, {str(source)!r}); from uav_isac_ros.nodes.sensing import main; sys.exit(main())"
    with open(log, "w") as fh:
        return subprocess.Popen([sys.executable, "-c", code, "--ros-args", "--params-file", str(ROOT / "config" / "params.yaml")],
                                stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=source)


def percentile(values: list[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def run(args) -> dict:
    domain = free_domain_id()
    os.environ.update(isolated_env(domain))
    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from nav_msgs.msg import Path as RosPath
    from rclpy.executors import SingleThreadedExecutor
    from uav_isac_ros.nodes.base import latched_qos, request_qos

    from msg_adapters import conversions as cv
    from msg_adapters.parameters import PLAN_PARAMETERS_TOPIC, plan_parameters_to_ros
    from rcl_interfaces.msg import ParameterEvent
    from uav_isac_ros.scenario import load_scenario

    log = Path(args.log_dir) / "bench_sensing.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    proc = start_sensing(Path(args.source).resolve(), isolated_env(domain), log)
    rclpy.init()
    node = rclpy.create_node("bench_client")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    latched, all_qos = latched_qos(), request_qos()
    out: dict = {"burst": args.burst, "source": str(args.source), "domain_id": domain}
    try:
        sc = load_scenario(ROOT / "config" / "paper.yaml")
        ang = np.linspace(0.0, 2 * np.pi, sc.num_slots, endpoint=False)
        xy = np.column_stack((100.0 * np.cos(ang), 100.0 * np.sin(ang)))
        start_ns = node.get_clock().now().nanoseconds
        path = cv.path_to_ros(xy, sc.altitude_m, start_ns, sc.period_s / sc.num_slots, "map")
        pub_path = node.create_publisher(RosPath, "trajectory", latched)
        pub_params = node.create_publisher(ParameterEvent, PLAN_PARAMETERS_TOPIC, latched)
        pub_params.publish(plan_parameters_to_ros(sc.to_dict(), "/planner", start_ns))
        pub_path.publish(path)
        for kind in ("localization", "detection"):
            received: dict[int, list[float]] = {}
            lock = threading.Lock()

            def on_result(msg, received=received, lock=lock):
                t = time.perf_counter()
                with lock:
                    received.setdefault(cv.time_from_ros(msg.header.stamp), []).append(t)

            pub = node.create_publisher(PointStamped, f"{kind}_requests", all_qos)
            node.create_subscription(DiagnosticArray, f"{kind}_results", on_result, all_qos)
            deadline = time.monotonic() + 60.0
            while pub.get_subscription_count() < 1 or pub_path.get_subscription_count() < 1:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError(f"the sensing node did not come up (see {log})")
                time.sleep(0.05)
            # warm-up: wait until the node answers with the trajectory (not "no active trajectory")
            probe = 1
            while True:
                pub.publish(cv.point_to_ros([0.0, 0.0], "map", probe))
                time.sleep(0.2)
                with lock:
                    if probe in received:
                        break
                probe += 1
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no answer from the sensing node (see {log})")
            time.sleep(0.5)
            with lock:
                received.clear()
            rng = np.random.default_rng(0)
            points = rng.uniform(-60.0, 60.0, size=(args.burst, 2))
            stamps = start_ns + 1_000_000 + np.arange(args.burst, dtype=np.int64) * 1000  # unique, 1 us apart
            msgs = [cv.point_to_ros(p, "map", int(s)) for p, s in zip(points, stamps)]
            sent: dict[int, float] = {}
            t0 = time.perf_counter()
            for m, s in zip(msgs, stamps):
                sent[int(s)] = time.perf_counter()
                pub.publish(m)
            t_pub = time.perf_counter() - t0
            last_change, last_count = time.monotonic(), -1
            while True:
                with lock:
                    count = len(received)
                if count >= args.burst:
                    break
                if count != last_count:
                    last_change, last_count = time.monotonic(), count
                elif time.monotonic() - last_change > args.idle_s:
                    break
                time.sleep(0.02)
            time.sleep(0.3)  # late duplicates
            with lock:
                got = {k: list(v) for k, v in received.items() if k in sent}
            answers = [v[0] for v in got.values()]
            latency_ms = [1e3 * (got[k][0] - sent[k]) for k in got]
            span = (max(answers) - t0) if answers else float("nan")
            out[kind] = {
                "sent": args.burst, "answered": len(got), "answered_more_than_once": sum(len(v) > 1 for v in got.values()),
                "lost": args.burst - len(got), "publish_s": t_pub, "answers_per_s": len(got) / span if answers else 0.0,
                "latency_p50_ms": percentile(latency_ms, 50), "latency_p99_ms": percentile(latency_ms, 99),
            }
    finally:
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()
        rclpy.try_shutdown()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
    return out


def region_latency(args) -> dict:
    """Answers while 1000-vertex regions arrive: a localization request every ``--region-period-ms`` for
    ``--region-s`` seconds; ``--region-count`` star polygons of 1000 vertices (new ids) are published one per
    second from the first second on. Latency = answer received - request published, of the requests sent from
    0.1 s before a region was published to 1.5 s after (the arrival window), and of the others."""
    domain = free_domain_id()
    os.environ.update(isolated_env(domain))
    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, PolygonInstanceStamped
    from nav_msgs.msg import Path as RosPath
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.executors import SingleThreadedExecutor

    from msg_adapters import conversions as cv
    from msg_adapters.parameters import PLAN_PARAMETERS_TOPIC, plan_parameters_to_ros
    from uav_isac_ros.model.regions import Polygon
    from uav_isac_ros.nodes.base import latched_qos, request_qos
    from uav_isac_ros.scenario import load_scenario

    log = Path(args.log_dir) / "bench_sensing_region.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    proc = start_sensing(Path(args.source).resolve(), isolated_env(domain), log)
    rclpy.init()
    node = rclpy.create_node("bench_region_client")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    received: dict[int, float] = {}
    lock = threading.Lock()

    def on_result(msg):
        t = time.perf_counter()
        with lock:
            received.setdefault(cv.time_from_ros(msg.header.stamp), t)
    try:
        sc = load_scenario(ROOT / "config" / "paper.yaml")
        ang = np.linspace(0.0, 2 * np.pi, sc.num_slots, endpoint=False)
        xy = np.column_stack((100.0 * np.cos(ang), 100.0 * np.sin(ang)))
        start_ns = node.get_clock().now().nanoseconds
        pub_path = node.create_publisher(RosPath, "trajectory", latched_qos())
        pub_params = node.create_publisher(ParameterEvent, PLAN_PARAMETERS_TOPIC, latched_qos())
        pub_regions = node.create_publisher(PolygonInstanceStamped, "sensing_regions", latched_qos(32))
        pub = node.create_publisher(PointStamped, "localization_requests", request_qos())
        node.create_subscription(DiagnosticArray, "localization_results", on_result, request_qos())
        pub_params.publish(plan_parameters_to_ros(sc.to_dict(), "/planner", start_ns))
        pub_path.publish(cv.path_to_ros(xy, sc.altitude_m, start_ns, sc.period_s / sc.num_slots, "map"))
        for msg in cv.region_to_ros(sc.region, "map", start_ns):
            pub_regions.publish(msg)
        deadline = time.monotonic() + 60.0
        probe = 1
        while True:  # until the node answers (and has the trajectory)
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"the sensing node did not come up (see {log})")
            pub.publish(cv.point_to_ros([0.0, 0.0], "map", probe))
            time.sleep(0.2)
            with lock:
                if probe in received:
                    break
            probe += 1
        time.sleep(1.0)
        rng = np.random.default_rng(1)
        polys = []
        for k in range(args.region_count):
            n = 1000
            a = 2 * np.pi * (np.arange(n) + rng.uniform(0.1, 0.9, n)) / n
            r = rng.uniform(30, 50, n)
            polys.append(cv.polygon_to_ros(Polygon(tuple(zip(200.0 * (k + 1) + r * np.cos(a), r * np.sin(a)))),
                                           100 + k, "map", start_ns))
        sent: dict[int, float] = {}
        region_at: list[float] = []
        t0 = time.perf_counter()
        stamp = start_ns + 10**9
        period_s = args.region_period_ms / 1e3
        k = 0
        while time.perf_counter() - t0 < args.region_s:
            now = time.perf_counter()
            if len(region_at) < len(polys) and now - t0 >= 1.0 + len(region_at):
                region_at.append(time.perf_counter())
                pub_regions.publish(polys[len(region_at) - 1])
            stamp += 1
            sent[stamp] = time.perf_counter()
            pub.publish(cv.point_to_ros([0.0, 0.0], "map", stamp))
            k += 1
            time.sleep(max(0.0, t0 + k * period_s - time.perf_counter()))
        time.sleep(2.0)
        with lock:
            got = dict(received)
        during, other, lost = [], [], 0
        for s, t in sent.items():
            if s not in got:
                lost += 1
                continue
            ms = 1e3 * (got[s] - t)
            (during if any(ra - 0.1 <= t <= ra + 1.5 for ra in region_at) else other).append(ms)
        return {"regions": len(region_at), "vertices": 1000, "requests": len(sent), "lost": lost,
                "during_max_ms": max(during) if during else float("nan"), "during_p99_ms": percentile(during, 99),
                "during_p50_ms": percentile(during, 50), "other_max_ms": max(other) if other else float("nan"),
                "other_p50_ms": percentile(other, 50), "source": str(args.source)}
    finally:
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()
        rclpy.try_shutdown()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()


def print_region(r: dict) -> None:
    print(f"\nsensing answers while {r['regions']} regions of {r['vertices']} vertices arrive ({r['source']}): "
          f"{r['requests']} localization requests, {r['lost']} lost")
    print(f"  arrival windows: max {r['during_max_ms']:.1f} ms, p99 {r['during_p99_ms']:.1f} ms, p50 {r['during_p50_ms']:.1f} ms;"
          f" otherwise: max {r['other_max_ms']:.1f} ms, p50 {r['other_p50_ms']:.1f} ms")


def _warm_objective(result) -> str:
    """The best min throughput the warm start's iterations reached (records before the cold start's), or
    "refused" when the warm start failed the exact check."""
    recs = result.iterations
    if any(rec.phase in ("nlp", "continuation") for rec in recs):  # default: the warm start's records say "warm: ..."
        warm = [rec.best_min_throughput_bits_per_hz for rec in recs if rec.note.startswith("warm:") and rec.accepted]
        return f"{max(warm):.4f}" if warm else "refused"
    if not recs or not recs[0].note.startswith("warm start accepted"):
        return "refused"
    best = float("nan")
    for rec in recs[1:]:
        if rec.phase == "feasibility":  # the cold start begins
            break
        if rec.phase == "scp" and rec.accepted:
            best = rec.best_min_throughput_bits_per_hz
    return f"{best:.4f}"


def replan_figures(time_limit_s: float) -> list[dict]:
    import numpy as np

    from uav_isac_ros.model.loop import Loop
    from uav_isac_ros.scenario import load_scenario
    from uav_isac_ros.planner import plan

    base = load_scenario(ROOT / "config" / "paper.yaml").with_updates(time_limit_s=time_limit_s)
    users = base.users_m
    moved = users.copy()
    moved[0] += (60.0, 0.0)
    cases = [("same inputs, t_s = 15 s (between poses)", base, base, 15.0),
             ("same inputs, t_s = 16 s (at pose 4)", base, base, 16.0),
             ("user 0 moved 60 m", base, base.with_updates(users=moved.tolist()), 16.0),
             ("5 -> 4 users", base, base.with_updates(users=users[:4].tolist()), 16.0),
             ("crb_max_m2 10 -> 5", base, base.with_updates(crb_max_m2=5.0), 16.0)]
    old_plans: dict[int, object] = {}
    rows = []
    for name, old_sc, new_sc, ts_s in cases:
        old = old_plans.setdefault(id(old_sc), plan(old_sc))
        loop = Loop(np.asarray(old.xy_m), 0, old.slot_s)
        ts = int(ts_s * 1e9)
        fixed, warm = loop.position_at(ts), loop.resampled(ts, new_sc.num_slots, new_sc.period_s / new_sc.num_slots)
        t0 = time.perf_counter()
        cold = plan(new_sc, fixed_start_m=fixed)
        t1 = time.perf_counter()
        chosen = plan(new_sc, initial_xy_m=warm, fixed_start_m=fixed)
        t2 = time.perf_counter()
        free = plan(new_sc)
        step = np.linalg.norm(np.roll(chosen.xy_m, -1, axis=0) - chosen.xy_m, axis=1).max() / (new_sc.max_speed_mps * chosen.slot_s)
        rows.append({"case": name, "cold": cold.min_throughput_bits_per_hz, "cold_s": t1 - t0,
                     "warm": _warm_objective(chosen), "chosen": chosen.min_throughput_bits_per_hz, "start": chosen.start,
                     "chosen_s": t2 - t1, "unpinned": free.min_throughput_bits_per_hz,
                     "gap_m": float(np.linalg.norm(chosen.xy_m[0] - fixed)), "max_step_ratio": float(step)})
    return rows


POLYGON_SCRIPT = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from uav_isac_ros.model.regions import Polygon
from uav_isac_ros.scenario import load_scenario
from uav_isac_ros.planner import plan
from uav_isac_ros.model import omega as deployment

def shape(kind, n):
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    if kind == "star":
        rng = np.random.default_rng(1)
        ang = 2 * np.pi * (np.arange(n) + rng.uniform(0.1, 0.9, n)) / n
        r = rng.uniform(30, 50, n)
    elif kind == "lobes":
        r = 40 + 8 * np.sin(5 * ang)
    else:
        r = np.full(n, 50.0)
    return np.column_stack((r * np.cos(ang), r * np.sin(ang)))

out = []
sc = load_scenario(sys.argv[2]).with_updates(time_limit_s=float(sys.argv[3]))
for kind, n in json.loads(sys.argv[4]):
    v = shape(kind, n)
    t = time.perf_counter(); Polygon(tuple(map(tuple, v))); val = time.perf_counter() - t
    s2 = sc.with_updates(sensing_regions=[{"polygon": v.tolist()}])
    try:
        full = deployment.Omega.of(s2.region, 250.0, prune=False).radii_m.size
    except TypeError:  # before pruning existed
        full = None
    t = time.perf_counter(); r = plan(s2); wall = time.perf_counter() - t
    out.append({"polygon": f"{kind} {n}", "validate_s": val, "plan_s": wall, "omega_discs": int(r.omega.radii_m.size),
                "hull_discs": full, "status": r.status, "min_throughput": r.min_throughput_bits_per_hz})
print(json.dumps(out))
"""

POLYGONS = [("regular", 4), ("regular", 32), ("star", 300), ("star", 1000), ("lobes", 1000), ("regular", 1000)]


def polygon_figures(source: Path, time_limit_s: float, polygons=POLYGONS) -> list[dict]:
    run = subprocess.run([sys.executable, "-c", POLYGON_SCRIPT, str(source), str(ROOT / "config" / "paper.yaml"),
                          str(time_limit_s), json.dumps(polygons)], capture_output=True, text=True, cwd=source)
    if run.returncode:
        raise RuntimeError(f"polygon timings failed:\n{run.stderr[-3000:]}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def print_burst(res: dict, burst: int) -> None:
    print(f"sensing node, burst of {burst} requests from one reliable KEEP_ALL publisher ({res['source']})")
    print(f"{'kind':<13} {'sent':>5} {'answered':>8} {'twice+':>6} {'lost':>5} {'answers/s':>10} {'p50 [ms]':>9} {'p99 [ms]':>9}")
    for kind in ("localization", "detection"):
        r = res[kind]
        print(f"{kind:<13} {r['sent']:>5} {r['answered']:>8} {r['answered_more_than_once']:>6} {r['lost']:>5} "
              f"{r['answers_per_s']:>10.0f} {r['latency_p50_ms']:>9.1f} {r['latency_p99_ms']:>9.1f}")


def print_replan(rows: list[dict]) -> None:
    print("\nre-plan continuing the old loop at t_s (min throughput, bits/Hz; pinned at p_old(t_s))")
    print(f"{'case':<40} {'cold':>9} {'warm':>9} {'returned':>9} {'start':>5} {'unpinned':>9} {'gap [m]':>8} "
          f"{'step/lim':>8} {'cold [s]':>8} {'both [s]':>8}")
    for r in rows:
        print(f"{r['case']:<40} {r['cold']:>9.4f} {r['warm']:>9} {r['chosen']:>9.4f} {r['start']:>5} {r['unpinned']:>9.4f} "
              f"{r['gap_m']:>8.1e} {r['max_step_ratio']:>8.4f} {r['cold_s']:>8.2f} {r['chosen_s']:>8.2f}")


def print_polygons(rows: list[dict], source: str) -> None:
    print(f"\nlarge polygons: the reference scenario with its disc replaced ({source})")
    print(f"{'polygon':<14} {'validate [ms]':>13} {'hull discs':>10} {'Omega discs':>11} {'plan [s]':>8} {'status':<16} {'min U':>9}")
    for r in rows:
        hull = "" if r["hull_discs"] is None else r["hull_discs"]
        print(f"{r['polygon']:<14} {1e3 * r['validate_s']:>13.2f} {hull:>10} {r['omega_discs']:>11} {r['plan_s']:>8.2f} "
              f"{r['status']:<16} {r['min_throughput']:>9.4f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", default="burst,region,replan,polygons",
                    help="comma-separated: burst, region, replan, polygons")
    ap.add_argument("--region-count", type=int, default=3, help="region: 1000-vertex regions published, one a second")
    ap.add_argument("--region-s", type=float, default=6.0, help="region: how long requests are sent [s]")
    ap.add_argument("--region-period-ms", type=float, default=20.0, help="region: one request every this long [ms]")
    ap.add_argument("--time-limit", type=float, default=120.0, help="time limit of every plan [s]")
    ap.add_argument("--burst", type=int, default=1000, help="requests per burst")
    ap.add_argument("--source", default=str(ROOT), help="checkout whose sensing node runs (default: this one)")
    ap.add_argument("--idle-s", type=float, default=5.0, help="stop waiting after this long without a new answer")
    ap.add_argument("--log-dir", default=str(ROOT / "bench"), help="where the node's log goes")
    ap.add_argument("--output", default=str(ROOT / "bench" / "results_ros.json"))
    args = ap.parse_args(argv)
    parts = set(args.parts.split(","))
    res: dict = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
                 "date": time.strftime("%Y-%m-%d %H:%M"), "source": str(args.source)}
    if "burst" in parts:
        res["burst"] = run(args)
        print_burst(res["burst"], args.burst)
    if "region" in parts:
        res["region"] = region_latency(args)
        print_region(res["region"])
    if "replan" in parts:
        res["replan"] = replan_figures(args.time_limit)
        print_replan(res["replan"])
    if "polygons" in parts:
        res["polygons"] = polygon_figures(Path(args.source).resolve(), args.time_limit)
        print_polygons(res["polygons"], args.source)
    out = Path(args.output)
    kept = json.loads(out.read_text()) if out.exists() else {}
    out.write_text(json.dumps({**kept, **res}, indent=2) + "\n")  # the parts not run keep their figures
    return 0


if __name__ == "__main__":
    sys.exit(main())
