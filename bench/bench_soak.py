"""Soak benchmark (issue 16, point 5; issue 23; ``make bench``, not a test): the planner, sensing and trajectory
server nodes as processes for a long run with moving users, a steady request stream, a vehicle pose stream and
planner kills.

The nodes run as users run them (``.venv/bin/planner`` and ``.venv/bin/sensing`` with ``--ros-args --params-file
config/params.yaml``; ``.venv/bin/trajectory_server`` with ``--params-file config/trajectory_server.yaml -p
setpoint_rate_hz:=R``, or, in a venv installed before that script existed, its entry point
``uav_isac_ros.nodes.launch:trajectory_server`` through this Python, as ``examples/run_demo.py`` does) on a free ROS
domain with discovery limited to this machine (``uav_isac_ros.nodes.domain.isolated_env``); the planner gets ``-p
state_dir:=DIR``, DIR in a fresh temporary folder (so a kept plan never comes from another run). The trajectory
server is the one source of ``setpoint`` (it streams the planner's latched ``trajectory_timed``); it is never
killed. A client node in this process, for ``--minutes`` (or ``--duration-s``; default 30 min):

- **re-plans** every ``--replan-every-s`` (20 s): the users (those of ``config/paper.yaml``) drift
  ``--drift-m`` metres (random walk, seeded) inside the paper's 400 m x 400 m area and within
  ``--max-offset-m`` of where they began; the users are published latched, the regions of
  config/paper.yaml once on ``sensing_regions`` (latched, depth 32), then ``planner/plan`` is called;
- **requests**: ``--rate-hz`` (50) per second in total, localization and detection alternately, from
  reliable KEEP_ALL publishers, stamped with unique times (now); answers are matched by their
  ``request_stamp``; a request not answered within ``--lost-after-s`` (5 s) is lost, a second answer
  is a duplicate; in-region answers that are not detected / not satisfied are counted (must be 0);
- **a vehicle**: ``vehicle_pose`` (geometry_msgs/PoseStamped, best effort) at ``--pose-rate-hz`` (20)
  that follows the last ``setpoint`` at up to 1.5 times the speed limit (the server's transfer start and
  tracking monitor input);
- **planner kills**: SIGKILL of the planner process at ``--kill-offset-s + k * --kill-every-s`` (600 s;
  the offset, default half a re-plan period, puts the kill between two re-plans: mid-flight, not
  mid-solve) and an immediate restart with the same arguments; measured per kill: **setpoint continuity**,
  the largest gap between consecutive setpoints from ``--kill-window-before-s`` (5 s) before the kill to
  ``--kill-window-after-s`` (30 s) after it, against ``--max-setpoint-gap-s`` (default 2.5 setpoint periods: 0.25 s
  at 10 Hz, issue 23): by stamp (the server stamps a setpoint when it publishes it: its stream, the verdict) and by
  arrival in this client (that adds the transport and this process's own delays on a shared machine: reported,
  with a verdict of its own, not in the exit code), the setpoints received there against the rate, the largest
  distance of a setpoint from the old loop from the kill to the next ``planner/plan`` call (the server keeps
  streaming it); the time from the restart to the first ``trajectory``, whether it came unasked (before the next
  ``planner/plan`` call) and with the header.stamp (and poses) it had before the kill; and processes of the killed
  planner's process group left running (workers);
- throughout: every step between consecutive ``setpoint`` messages (by stamp) against the speed limit
  (``max_speed_mps`` of the params file): |dp| / dt <= V (1 + ``--speed-rel-tol``) + ``--speed-abs-tol-m``
  / dt; the largest implied speed and every step above it (a jump), with times; the longest gap
  between setpoints (by stamp and by arrival) and the measured setpoint rate; the server's WARN lines (a
  held-up stream, tracking); the RSS of the three nodes (and of their child processes) from /proc every
  ``--rss-every-s`` (10 s): first, max, last, per planner process, for the sensing node and the server.

A progress line every ``--progress-every-s`` (30 s), a table at the end, everything in
``bench/soak_results.json`` (``--output``). Every wait is bounded, every process is ended in a
``finally`` (SIGINT, then SIGKILL). Node logs go to the temporary folder (printed; kept).

A short run: ``--minutes 3 --kill-every-s 60 --output /tmp/soak_3min.json`` (kills at 70 s and 130 s). ``--source
DIR`` runs the nodes from another checkout (``git archive HEAD | tar -x -C DIR``) with this venv's Python.
``--no-state-dir-param`` leaves ``state_dir`` out: the planner declares it (read-only) since issue 16, and
an older planner ignores the override (rclpy ignores overrides of undeclared parameters), so it is passed
by default. Exit code 0 when no answer was lost, no setpoint step exceeded the speed limit and no gap between
setpoints around a kill (by stamp) exceeded ``--max-setpoint-gap-s``, else 1.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Optional

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from uav_isac_ros.nodes.domain import free_domain_id, isolated_env  # noqa: E402

NS = 1_000_000_000
AREA_HALF_M = 200.0  # the paper's area: 400 m x 400 m centred on the sensing disc


def wall_ns() -> int:
    return time.time_ns()


# -- processes ---------------------------------------------------------------------------------------
class NodeProc:
    """One node process (its own session, so its children can be found and ended), output in a log."""

    def __init__(self, name: str, cmd: list[str], env: dict, log: Path):
        self.name, self.log = name, log
        self.fh = open(log, "w")
        self.started_wall_ns = wall_ns()
        self.started_mono = time.monotonic()
        self.proc = subprocess.Popen(cmd, stdout=self.fh, stderr=subprocess.STDOUT, env=env, cwd=ROOT, start_new_session=True)
        self.pid = self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def text(self) -> str:
        try:
            return self.log.read_text(errors="replace")
        except OSError:
            return ""

    def stop(self, timeout_s: float = 15.0) -> dict:
        """SIGINT and wait, SIGKILL if it does not end; then SIGKILL whatever is left in its group."""
        how = "already exited"
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            how = "SIGINT"
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
                how = "SIGKILL after SIGINT timed out"
        left = kill_group(self.pid)
        self.fh.close()
        return {"how": how, "exit_code": self.proc.returncode, "group_left_killed": left}


def group_members(pgid: int) -> list[int]:
    """Pids of the processes of process group ``pgid`` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid:  # fields after the name: state, ppid, pgrp
                out.append(int(d))
        except (OSError, IndexError, ValueError):
            continue
    return out


def kill_group(pgid: int) -> int:
    """SIGKILL the processes left in a group this bench created (a node's session); how many there were."""
    left = group_members(pgid)
    if left:
        try:
            os.killpg(pgid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return len(left)


def cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace").strip()[:300]
    except OSError:
        return "?"


def rss_mb(pid: int) -> Optional[float]:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def group_rss_mb(pgid: int, leader: int) -> float:
    """RSS of the group's processes other than its leader (the node's workers), MB."""
    return sum(rss_mb(p) or 0.0 for p in group_members(pgid) if p != leader)


PARAMS = ROOT / "config" / "params.yaml"
SERVER_PARAMS = ROOT / "config" / "trajectory_server.yaml"


def node_cmd(name: str, source: Path, extra: list[str], params: Path = PARAMS) -> list[str]:
    """The command of a node: the venv's console script, or from another checkout its module's ``main`` through this
    Python. A venv installed before the ``trajectory_server`` existed lacks that script: it then runs its entry point
    (``uav_isac_ros.nodes.launch:trajectory_server``) through this Python, as ``examples/run_demo.py`` does."""
    ros_args = ["--ros-args", "--params-file", str(params), *extra]
    if source.resolve() == ROOT:
        exe = Path(sys.executable).parent / name
        if not exe.exists():
            exe = ROOT / ".venv" / "bin" / name
        if not exe.exists() and name == "trajectory_server":
            return [sys.executable, "-c", f"import sys; from uav_isac_ros.nodes.launch import {name}; sys.exit({name}())",
                    *ros_args]
        if not exe.exists():
            raise RuntimeError(f"{exe} not found: run `make venv` first (it installs the console scripts)")
        return [str(exe), *ros_args]
    code = (f"import sys; sys.path.insert(0, {str(source)!r}); from uav_isac_ros.nodes.{name} import main; "
            "sys.exit(main())")
    return [sys.executable, "-c", code, *ros_args]


def server_rate_hz() -> float:
    """``setpoint_rate_hz`` of config/trajectory_server.yaml (the server's default rate)."""
    import yaml

    data = yaml.safe_load(SERVER_PARAMS.read_text()) or {}
    return float(data["/**"]["ros__parameters"]["setpoint_rate_hz"])


# -- statistics ----------------------------------------------------------------------------------------
def percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    v = sorted(values)
    k = (len(v) - 1) * q / 100.0
    lo, hi = math.floor(k), math.ceil(k)
    return v[lo] + (v[hi] - v[lo]) * (k - lo)


def rss_summary(samples: list[tuple[float, float]], baseline_t_s: float = float("-inf")) -> dict:
    """first, max, last (MB) of (t_s, MB) samples; the baseline is the first sample at or after
    ``baseline_t_s`` (a planner's first plan: its solver stack is loaded then); growth = last - baseline,
    the least-squares slope from the baseline on, and flat = last <= 1.1 baseline + 10 MB."""
    if not samples:
        return {"samples": 0}
    ts, ms = [s[0] for s in samples], [s[1] for s in samples]
    b = next((i for i, t in enumerate(ts) if t >= baseline_t_s), len(ts) - 1)
    tb, mb = ts[b:], ms[b:]
    slope = float("nan")
    if len(tb) >= 3 and tb[-1] > tb[0]:
        tm, mm = sum(tb) / len(tb), sum(mb) / len(mb)
        den = sum((t - tm) ** 2 for t in tb)
        slope = sum((t - tm) * (m - mm) for t, m in zip(tb, mb)) / den * 3600.0 if den > 0 else float("nan")
    return {"samples": len(samples), "first_mb": ms[0], "baseline_mb": ms[b], "baseline_t_s": ts[b], "max_mb": max(ms),
            "last_mb": ms[-1], "growth_mb": ms[-1] - ms[b], "slope_mb_per_h": slope, "flat": ms[-1] <= 1.10 * ms[b] + 10.0,
            "samples_after_baseline": len(tb)}


# -- the client ----------------------------------------------------------------------------------------
class Soak:
    def __init__(self, args, scenario, t0_mono: float):
        self.args, self.sc = args, scenario
        self.t0 = t0_mono
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.v_max = float(scenario.max_speed_mps)
        # requests
        self.pending: dict[int, tuple[str, float, bool]] = {}  # stamp -> (kind, sent mono, inside region)
        self.answered: dict[int, float] = {}  # stamp -> latency s
        self.lost: dict[int, tuple[str, float]] = {}  # stamp -> (kind, sent t_s)
        self.counts = {k: {"sent": 0, "answered": 0, "duplicates": 0, "late": 0, "unknown": 0, "ok": 0, "warn": 0, "error": 0,
                           "inside_not_met": 0, "inside": 0} for k in ("detection", "localization")}
        self.not_met_examples: list[dict] = []
        self.error_examples: list[str] = []
        self.last_stamp = 0
        self.latencies: list[float] = []
        self.latency_max = (0.0, 0.0)  # (s, when: soak seconds)
        # setpoints and trajectories
        self.setpoints: list[tuple[int, float, float, float]] = []  # (stamp ns, x, y, received t_s)
        self.steps_checked = 0
        self.max_speed = (0.0, None)  # (implied speed, info)
        self.jumps: list[dict] = []
        self.max_gap = (0.0, None)  # by stamp
        self.max_arrival_gap = (0.0, None)  # by arrival here (soak seconds)
        self.out_of_order = 0
        self.last_sp: Optional[tuple[int, float, float]] = None
        self.trajectories: list[dict] = []  # stamp, received t_s, wall ns, poses
        self.vehicle: Optional[list[float]] = None
        self.vehicle_err_max = 0.0
        self.poses_sent = 0

    def t(self) -> float:
        return time.monotonic() - self.t0

    # callbacks (executor threads)
    def on_setpoint(self, msg) -> None:
        s = int(msg.header.stamp.sec) * NS + int(msg.header.stamp.nanosec)
        x, y = float(msg.pose.position.x), float(msg.pose.position.y)
        t = self.t()
        with self.lock:
            if self.setpoints and t - self.setpoints[-1][3] > self.max_arrival_gap[0]:
                self.max_arrival_gap = (t - self.setpoints[-1][3], {"t_s": round(t, 3), "dt_s": t - self.setpoints[-1][3]})
            self.setpoints.append((s, x, y, t))
            prev = self.last_sp
            if prev is not None and s <= prev[0]:
                self.out_of_order += 1
                return
            self.last_sp = (s, x, y)
        if prev is None:
            return
        dt = (s - prev[0]) / NS
        dp = math.hypot(x - prev[1], y - prev[2])
        speed = dp / dt
        info = {"t_s": round(t, 3), "stamp": f"{s // NS}.{s % NS:09d}", "dp_m": dp, "dt_s": dt, "speed_mps": speed,
                "from": [prev[1], prev[2]], "to": [x, y]}
        with self.lock:
            self.steps_checked += 1
            if speed > self.max_speed[0]:
                self.max_speed = (speed, info)
            if dt > self.max_gap[0]:
                self.max_gap = (dt, info)
            if dp > self.v_max * dt * (1.0 + self.args.speed_rel_tol) + self.args.speed_abs_tol_m:
                self.jumps.append(info)

    def on_trajectory(self, msg) -> None:
        s = int(msg.header.stamp.sec) * NS + int(msg.header.stamp.nanosec)
        poses = [(float(p.pose.position.x), float(p.pose.position.y)) for p in msg.poses]
        slot_s = ((int(msg.poses[-1].header.stamp.sec) * NS + int(msg.poses[-1].header.stamp.nanosec)) - s) / NS / max(len(poses) - 1, 1)
        with self.lock:
            self.trajectories.append({"stamp_ns": s, "t_s": self.t(), "wall_ns": wall_ns(), "poses": poses, "slot_s": slot_s})

    def on_result(self, kind: str, msg) -> None:
        from msg_adapters.diagnostics import diagnostic_values

        now = time.monotonic()
        for st in msg.status:
            try:
                v = diagnostic_values(st)
                sec, nsec = v["request_stamp"].split(".")
                key = int(sec) * NS + int(nsec)
            except (KeyError, ValueError):
                with self.lock:
                    self.counts[kind]["unknown"] += 1
                continue
            level = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)
            with self.lock:
                c = self.counts[kind]
                if key in self.pending:
                    _, sent, inside = self.pending.pop(key)
                    self.answered[key] = now - sent
                    self.latencies.append(now - sent)
                    if now - sent > self.latency_max[0]:
                        self.latency_max = (now - sent, now - self.t0)
                    c["answered"] += 1
                    c[{0: "ok", 1: "warn"}.get(level, "error")] += 1
                    if level >= 2 and len(self.error_examples) < 10:
                        self.error_examples.append(f"{kind}: {st.message}")
                    met = v.get("detected" if kind == "detection" else "satisfied") == "true"
                    if v.get("inside_region") == "true":
                        c["inside"] += 1
                        if not met:
                            c["inside_not_met"] += 1
                            if len(self.not_met_examples) < 10:
                                self.not_met_examples.append({"kind": kind, "t_s": round(self.t(), 3), **v})
                elif key in self.answered:
                    c["duplicates"] += 1
                elif key in self.lost:
                    c["late"] += 1
                else:
                    c["unknown"] += 1

    def expire(self) -> None:
        """Requests older than the loss deadline are lost."""
        limit = time.monotonic() - self.args.lost_after_s
        with self.lock:
            old = [k for k, (_, sent, _) in self.pending.items() if sent < limit]
            for k in old:
                kind, sent, _ = self.pending.pop(k)
                self.lost[k] = (kind, sent - self.t0)

    def next_stamp(self) -> int:
        s = max(wall_ns(), self.last_stamp + 1000)  # unique, at least 1 us apart
        self.last_stamp = s
        return s


def point_in_area(rng) -> tuple[tuple[float, float], bool]:
    """A request target: 80 % in the sensing disc (radius 50 m at the centre), 20 % up to 150 m out."""
    import numpy as np

    if rng.random() < 0.8:
        r, a = 48.0 * math.sqrt(rng.random()), rng.uniform(0, 2 * np.pi)
        return (r * math.cos(a), r * math.sin(a)), True
    r, a = rng.uniform(60.0, 150.0), rng.uniform(0, 2 * np.pi)
    return (r * math.cos(a), r * math.sin(a)), False


def requester(soak: Soak, node, pubs: dict, end_mono: float) -> None:
    import numpy as np

    from msg_adapters.conversions import point_to_ros

    rng = np.random.default_rng(soak.args.seed + 1)
    period = 1.0 / soak.args.rate_hz
    k = 0
    nxt = time.monotonic()
    frame = soak.sc.frame_id
    while not soak.stop.is_set() and time.monotonic() < end_mono:
        kind = "localization" if k % 2 == 0 else "detection"
        xy, inside = point_in_area(rng)
        with soak.lock:
            stamp = soak.next_stamp()
            soak.pending[stamp] = (kind, time.monotonic(), inside)
            soak.counts[kind]["sent"] += 1
        pubs[kind].publish(point_to_ros(xy, frame, stamp))
        k += 1
        nxt += period
        delay = nxt - time.monotonic()
        if delay > 0:
            soak.stop.wait(delay)
        elif delay < -1.0:  # far behind (a stalled process): do not burst to catch up
            nxt = time.monotonic()


def vehicle(soak: Soak, pub, end_mono: float) -> None:
    from geometry_msgs.msg import PoseStamped

    from msg_adapters.conversions import header_to_ros

    dt = 1.0 / soak.args.pose_rate_hz
    vmax = 1.5 * soak.v_max
    nxt = time.monotonic()
    last = time.monotonic()
    while not soak.stop.is_set() and time.monotonic() < end_mono:
        with soak.lock:
            sp = soak.last_sp
        now = time.monotonic()
        if sp is not None:
            if soak.vehicle is None:
                soak.vehicle = [sp[1], sp[2]]
            q = soak.vehicle
            ex, ey = sp[1] - q[0], sp[2] - q[1]
            d = math.hypot(ex, ey)
            step = min(d, vmax * (now - last))
            if d > 0:
                q[0] += ex / d * step
                q[1] += ey / d * step
            soak.vehicle_err_max = max(soak.vehicle_err_max, math.hypot(sp[1] - q[0], sp[2] - q[1]))
            msg = PoseStamped(header=header_to_ros(soak.sc.frame_id, wall_ns()))
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = q[0], q[1], float(soak.sc.altitude_m)
            msg.pose.orientation.w = 1.0
            pub.publish(msg)
            soak.poses_sent += 1
        last = now
        nxt += dt
        delay = nxt - time.monotonic()
        if delay > 0:
            soak.stop.wait(delay)
        else:
            nxt = time.monotonic()


class Users:
    """The paper's users on a seeded random walk: ``drift_m`` per step, inside the area and within
    ``max_offset_m`` of where they began."""

    def __init__(self, users_m, drift_m: float, max_offset_m: float, seed: int):
        import numpy as np

        self.np = np
        self.home = np.asarray(users_m, float)
        self.xy = self.home.copy()
        self.drift, self.max_offset = drift_m, max_offset_m
        self.rng = np.random.default_rng(seed)

    def step(self):
        np = self.np
        for _ in range(20):
            a = self.rng.uniform(0, 2 * np.pi, len(self.xy))
            cand = self.xy + self.drift * np.column_stack((np.cos(a), np.sin(a)))
            ok = (np.abs(cand) <= AREA_HALF_M - 5.0).all(axis=1) & (np.linalg.norm(cand - self.home, axis=1) <= self.max_offset)
            self.xy = np.where(ok[:, None], cand, self.xy)
            if ok.all():
                break
        return self.xy.copy()


def parse_switch(message: str) -> str:
    if "DISCONTINUOUS" in message:
        return "discontinuous"
    if "continuous switch" in message:
        return "continuous"
    if "first plan" in message:
        return "first"
    return "?"


# -- the run ---------------------------------------------------------------------------------------------
def run(args) -> dict:
    domain = free_domain_id()
    env = isolated_env(domain)
    os.environ.update(env)
    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, PolygonInstanceStamped, PoseArray, PoseStamped
    from nav_msgs.msg import Path as RosPath
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_srvs.srv import Trigger

    from msg_adapters.conversions import region_to_ros, users_to_ros
    from uav_isac_ros.model.loop import Loop
    from uav_isac_ros.nodes.base import latched_qos, request_qos, results_qos
    from uav_isac_ros.scenario import load_scenario

    sc = load_scenario(ROOT / "config" / "paper.yaml")
    work = Path(tempfile.mkdtemp(prefix="uav_isac_soak_"))
    state_dir = work / "planner_state"
    state_dir.mkdir()
    log_dir = Path(args.log_dir).resolve() if args.log_dir else work
    log_dir.mkdir(parents=True, exist_ok=True)
    source = Path(args.source).resolve()
    planner_extra = ["-p", f"state_dir:={state_dir}"] if args.state_dir_param else []
    print(f"soak: ROS_DOMAIN_ID={domain} (LOCALHOST), nodes from {source}, logs in {log_dir}, "
          f"state_dir {state_dir if args.state_dir_param else '(not passed)'}", flush=True)
    out: dict = {"options": vars(args), "domain_id": domain, "log_dir": str(log_dir), "state_dir": str(state_dir),
                 "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
                 "max_speed_mps": sc.max_speed_mps}
    try:
        out["git_head"] = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                                         timeout=10).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        pass

    planners: list[NodeProc] = []
    sensing: Optional[NodeProc] = None
    server: Optional[NodeProc] = None
    stops: list[dict] = []
    rss: dict[str, list] = {"sensing": [], "sensing_children": [], "server": [], "server_children": []}
    planner_rss: list[list] = []
    planner_children_rss: list[list] = []
    restarts: list[dict] = []
    replans: list[dict] = []
    progress: list[str] = []
    soak: Optional[Soak] = None
    executor = None
    node = None
    threads: list[threading.Thread] = []
    context = rclpy.Context()
    rclpy.init(context=context)
    hard_end = time.monotonic() + args.duration_s + args.startup_timeout_s + args.plan_timeout_s + 120.0

    def start_planner(i: int) -> NodeProc:
        p = NodeProc("planner", node_cmd("planner", source, planner_extra), env, log_dir / f"planner_{i}.log")
        planners.append(p)
        planner_rss.append([])
        planner_children_rss.append([])
        return p

    try:
        sensing = NodeProc("sensing", node_cmd("sensing", source, []), env, log_dir / "sensing.log")
        server = NodeProc("trajectory_server", node_cmd("trajectory_server", source,
                                                        ["-p", f"setpoint_rate_hz:={float(args.setpoint_rate_hz)!r}"],
                                                        SERVER_PARAMS), env, log_dir / "trajectory_server.log")
        start_planner(0)
        node = rclpy.create_node("soak_client", context=context)
        executor = MultiThreadedExecutor(num_threads=4, context=context)
        executor.add_node(node)
        spin = threading.Thread(target=executor.spin, daemon=True)
        spin.start()
        t_setup = time.monotonic()
        soak = Soak(args, sc, t_setup)  # t0 reset when the stream starts
        pub_users = node.create_publisher(PoseArray, "users", latched_qos(1))
        pub_regions = node.create_publisher(PolygonInstanceStamped, "sensing_regions", latched_qos(32))
        pubs = {k: node.create_publisher(PointStamped, f"{k}_requests", request_qos()) for k in ("localization", "detection")}
        pose_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        pub_pose = node.create_publisher(PoseStamped, "vehicle_pose", pose_qos)
        # a callback group of its own: the setpoints' arrival is not held up behind the 50 Hz answers
        node.create_subscription(PoseStamped, "setpoint", soak.on_setpoint,
                                 QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.RELIABLE),
                                 callback_group=MutuallyExclusiveCallbackGroup())
        node.create_subscription(RosPath, "trajectory", soak.on_trajectory, latched_qos(1))
        for kind in ("localization", "detection"):
            node.create_subscription(DiagnosticArray, f"{kind}_results", lambda m, k=kind: soak.on_result(k, m), results_qos())
        plan_client = node.create_client(Trigger, "planner/plan")

        def wait(pred, timeout_s: float) -> bool:
            end = time.monotonic() + timeout_s
            while not pred():
                if time.monotonic() > end or time.monotonic() > hard_end:
                    return False
                time.sleep(0.05)
            return True

        if not wait(lambda: pub_users.get_subscription_count() >= 1 and pub_regions.get_subscription_count() >= 2
                    and pubs["localization"].get_subscription_count() >= 1 and pubs["detection"].get_subscription_count() >= 1
                    and pub_pose.get_subscription_count() >= 1 and "trajectory_server ready" in server.text(),
                    args.startup_timeout_s):
            raise RuntimeError(f"the nodes did not come up within {args.startup_timeout_s:g} s (logs in {log_dir})")
        users = Users(sc.users_m, args.drift_m, args.max_offset_m, args.seed)
        stamp0 = wall_ns()
        for m in region_to_ros(sc.region, sc.frame_id, stamp0):
            pub_regions.publish(m)

        def users_seen(p: NodeProc) -> int:
            return p.text().count("users: ")

        def call_plan(users_xy, why: str) -> dict:
            """Publish the users, wait until the planner took them, call planner/plan (bounded)."""
            p = planners[-1]
            rec = {"why": why, "t_s": round(soak.t(), 3), "planner": len(planners) - 1}
            before = users_seen(p)
            pub_users.publish(users_to_ros(users_xy, sc.frame_id, wall_ns()))
            # the planner logs "users: ..." when it took them; an acknowledgement would wait for the readers
            # of a killed planner too (matched until their lease expires)
            rec["users_taken"] = wait(lambda: users_seen(p) > before, 5.0)
            if not plan_client.wait_for_service(timeout_sec=30.0):
                rec.update(success=False, message="planner/plan not available within 30 s")
                return rec
            rec["called_wall_ns"] = wall_ns()
            began = time.monotonic()
            fut = plan_client.call_async(Trigger.Request())
            gen = len(planners)
            done = wait(lambda: fut.done() or len(planners) != gen, args.plan_timeout_s)
            rec["took_s"] = round(time.monotonic() - began, 3)
            if not fut.done():
                rec.update(success=False, message="interrupted by a planner kill" if len(planners) != gen else
                           f"no answer within {args.plan_timeout_s:g} s")
                if not done or len(planners) != gen:
                    fut.cancel()
                return rec
            res = fut.result()
            rec.update(success=bool(res.success), message=res.message, switch=parse_switch(res.message))
            return rec

        # the first plan, then the streams
        first = None
        end_first = time.monotonic() + args.plan_timeout_s
        failures = 0
        while time.monotonic() < end_first:
            first = call_plan(users.xy, "first")
            if first.get("success"):
                break
            if not str(first.get("message", "")).startswith(("no users", "no region", "busy", "inactive")):
                replans.append(first)  # a real failure: kept, and tried again (3 times at most)
                failures += 1
                print(f"soak: the first plan failed: {first.get('message')}", flush=True)
                if failures >= 3:
                    break
            time.sleep(0.5)
        if first and first.get("success"):
            replans.append(first)
        if not first or not first.get("success"):
            raise RuntimeError(f"the first plan failed: {first}")
        if not wait(lambda: soak.trajectories and soak.last_sp is not None, 30.0):
            raise RuntimeError("no trajectory or setpoint after the first plan")
        # warm-up: the sensing node answers with a trajectory
        from msg_adapters.conversions import point_to_ros
        probe_ok = False
        probe_end = time.monotonic() + 30.0
        probe_seen: list = []
        probe_sub = node.create_subscription(DiagnosticArray, "localization_results", probe_seen.append, results_qos())
        while time.monotonic() < probe_end and not probe_ok:
            pubs["localization"].publish(point_to_ros((0.0, 0.0), sc.frame_id, 1))
            time.sleep(0.3)
            probe_ok = any(st.level in (b"\x00", b"\x01", 0, 1) for m in probe_seen for st in m.status)
        node.destroy_subscription(probe_sub)
        if not probe_ok:
            raise RuntimeError("the sensing node does not answer with a trajectory")
        time.sleep(0.5)  # the probes' answers are gone (stamp 1: never pending)

        start = time.monotonic()
        with soak.lock:
            soak.t0 = start
            for c in soak.counts.values():
                c["unknown"] = 0  # the probes' answers
        for r in replans:
            r["t_s"] = round(r["t_s"] - (start - t_setup), 3)  # soak seconds: before the streams, negative
        first["t_s"] = 0.0
        end = start + args.duration_s
        print(f"soak: first plan in {first['took_s']:.1f} s ({first['message'][:100]}); streams start, {args.duration_s:g} s",
              flush=True)
        for target, a in ((requester, (soak, node, pubs, end)), (vehicle, (soak, pub_pose, end))):
            th = threading.Thread(target=target, args=a, daemon=True)
            th.start()
            threads.append(th)

        kill_times = []
        k = 1
        while args.kill_every_s > 0 and k * args.kill_every_s + args.kill_offset_s < args.duration_s:
            kill_times.append(k * args.kill_every_s + args.kill_offset_s)
            k += 1
        replan_lock = threading.Lock()
        replan_busy = threading.Event()
        replan_skipped = [0]

        def replanner() -> None:
            k = 1
            while not soak.stop.is_set():
                due = start + k * args.replan_every_s
                if due >= end:
                    return
                if soak.stop.wait(max(0.0, due - time.monotonic())):
                    return
                k += 1
                if replan_busy.is_set():
                    replan_skipped[0] += 1
                    continue
                replan_busy.set()
                try:
                    rec = call_plan(users.step(), "re-plan")
                    with replan_lock:
                        replans.append(rec)
                finally:
                    replan_busy.clear()

        th = threading.Thread(target=replanner, daemon=True)
        th.start()
        threads.append(th)

        next_rss = 0.0
        next_progress = args.progress_every_s
        restart: Optional[dict] = None

        def sample_rss(t: float) -> None:
            p = planners[-1]
            for lst, val in ((planner_rss[-1], rss_mb(p.pid)), (planner_children_rss[-1], group_rss_mb(p.pid, p.pid)),
                             (rss["sensing"], rss_mb(sensing.pid)), (rss["sensing_children"], group_rss_mb(sensing.pid, sensing.pid)),
                             (rss["server"], rss_mb(server.pid)), (rss["server_children"], group_rss_mb(server.pid, server.pid))):
                if val is not None:
                    lst.append((round(t, 1), round(val, 2)))

        def line(t: float) -> str:
            with soak.lock:
                sent = sum(c["sent"] for c in soak.counts.values())
                ans = sum(c["answered"] for c in soak.counts.values())
                dup = sum(c["duplicates"] for c in soak.counts.values())
                lost, pend, vmax, jumps = len(soak.lost), len(soak.pending), soak.max_speed[0], len(soak.jumps)
                nsp = len(soak.setpoints)
            ok = sum(1 for r in replans if r.get("success"))
            pr = planner_rss[-1][-1][1] if planner_rss[-1] else float("nan")
            sr = rss["sensing"][-1][1] if rss["sensing"] else float("nan")
            tr = rss["server"][-1][1] if rss["server"] else float("nan")
            return (f"[{t:6.0f} s] planner #{len(planners) - 1} pid {planners[-1].pid} | plans {ok}/{len(replans)} ok | "
                    f"requests {sent} sent {ans} answered {pend} pending {lost} lost {dup} dup | setpoints {nsp}, max "
                    f"{vmax:.2f} m/s, {jumps} jumps | RSS planner {pr:.0f} MB sensing {sr:.0f} MB server {tr:.0f} MB")

        while True:
            now = time.monotonic()
            t = now - start
            if now >= end or now > hard_end:
                break
            if sensing.proc.poll() is not None:
                raise RuntimeError(f"the sensing node exited with {sensing.proc.returncode} (log {sensing.log})")
            if server.proc.poll() is not None:
                raise RuntimeError(f"the trajectory server exited with {server.proc.returncode} (log {server.log})")
            if kill_times and t >= kill_times[0]:
                kill_times.pop(0)
                old = planners[-1]
                with soak.lock:
                    before = [tr for tr in soak.trajectories if tr["wall_ns"] < wall_ns()]
                    last_sp = soak.last_sp
                old_path = before[-1] if before else None
                busy = replan_busy.is_set()
                kill_wall, kill_t = wall_ns(), time.monotonic() - start
                os.kill(old.pid, signal.SIGKILL)
                old.proc.wait(timeout=10)
                new = start_planner(len(planners))  # at once; then what is left of the old one's group
                time.sleep(0.2)
                orphans = group_members(old.pid)
                orphan_cmds = [f"{o}: {cmdline(o) or '(exiting)'}" for o in orphans]
                wait(lambda: not group_members(old.pid), 3.0)  # a worker that dies with its parent is gone by then
                orphans_3s = group_members(old.pid)
                stops.append({"node": f"planner #{len(planners) - 2}", "pid": old.pid, "how": "SIGKILL (soak)",
                              "exit_code": old.proc.returncode,
                              "orphans_after_kill": len(orphans), "orphan_cmdlines": orphan_cmds,
                              "orphans_after_3s": len(orphans_3s), "orphans_killed": kill_group(old.pid)})
                old.fh.close()
                restart = {"t_s": round(new.started_mono - start, 3), "kill_t_s": round(kill_t, 3), "kill_wall_ns": kill_wall,
                           "restart_wall_ns": new.started_wall_ns,
                           "planner": len(planners) - 1, "orphans_after_kill": len(orphans), "orphans_after_3s": len(orphans_3s),
                           "orphan_cmdlines": orphan_cmds,
                           "old_path": old_path,
                           "last_setpoint_before": last_sp, "during_plan_call": busy}
                restarts.append(restart)
                print(f"[{t:6.0f} s] planner killed (SIGKILL, pid {old.pid}; processes of its group left after 0.2 s: "
                      f"{len(orphans)}, after 3 s: {len(orphans_3s)}) "
                      f"and restarted (pid {new.pid})", flush=True)
            if restart is not None and "done" not in restart:
                finish_restart(restart, soak, replans, planners, Loop, np, args, start, force=False)
            if t >= next_rss:
                sample_rss(t)
                next_rss += args.rss_every_s
            if t >= next_progress:
                s = line(t)
                progress.append(s)
                print(s, flush=True)
                next_progress += args.progress_every_s
            soak.expire()
            time.sleep(0.1)
        # drain: the last requests get their deadline
        soak.stop.set()
        for th in threads:
            th.join(timeout=args.plan_timeout_s + 40.0)
        drain_end = time.monotonic() + args.lost_after_s + 0.5
        while time.monotonic() < drain_end:
            with soak.lock:
                if not soak.pending:
                    break
            time.sleep(0.1)
        time.sleep(0.5)  # late duplicates
        with soak.lock:
            for k2, (kind, sent, _) in list(soak.pending.items()):
                soak.lost[k2] = (kind, sent - soak.t0)
            soak.pending.clear()
        sample_rss(time.monotonic() - start)
        for r in restarts:
            if "done" not in r:
                finish_restart(r, soak, replans, planners, Loop, np, args, start, force=True)
            after = [c for c in replans if c.get("called_wall_ns", 0) >= r["restart_wall_ns"]]
            if after:
                r["first_plan_call_after_s"] = round((after[0]["called_wall_ns"] - r["restart_wall_ns"]) / NS, 3)
                r["next_plan"] = {"success": after[0].get("success"), "switch": after[0].get("switch"),
                                  "message": str(after[0].get("message", ""))[-160:]}
        out["elapsed_s"] = round(time.monotonic() - start, 1)
        out["replans_skipped_busy"] = replan_skipped[0]  # a re-plan due while the previous call still ran
    except Exception as exc:  # noqa: BLE001 - the figures so far are still written
        out["error"] = f"{type(exc).__name__}: {exc}"
        print(f"soak: ERROR: {out['error']}", file=sys.stderr, flush=True)
    finally:
        if soak is not None:
            soak.stop.set()
        for th in threads:
            th.join(timeout=5.0)
        for i, p in enumerate(planners):
            if not p.fh.closed:
                stops.append({"node": f"planner #{i}", "pid": p.pid, **p.stop()})
        if sensing is not None:
            stops.append({"node": "sensing", "pid": sensing.pid, **sensing.stop()})
        if server is not None:
            stops.append({"node": "trajectory_server", "pid": server.pid, **server.stop()})
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    out.update(collect(soak, replans, restarts, stops, rss, planner_rss, planner_children_rss, planners, sensing, progress,
                       state_dir, args, server))
    return out


def setpoint_gaps(sps: list, lo_ns: int, hi_ns: int) -> dict:
    """The setpoints (stamp ns, x, y, received t_s) stamped in [lo_ns, hi_ns]: how many, the largest gap between two
    consecutive ones by stamp and by arrival here (with its time relative to ``lo_ns`` / the first arrival), the
    largest implied speed."""
    win = [sp for sp in sps if lo_ns <= sp[0] <= hi_ns]
    out: dict = {"setpoints": len(win)}
    if len(win) < 2:
        return out
    by_stamp = sorted(win)
    ds = [(b[0] - a[0]) / NS for a, b in zip(by_stamp, by_stamp[1:])]
    i = max(range(len(ds)), key=ds.__getitem__)
    da = [b[3] - a[3] for a, b in zip(win, win[1:])]  # arrival order
    j = max(range(len(da)), key=da.__getitem__)
    speeds = [math.hypot(b[1] - a[1], b[2] - a[2]) / d for a, b, d in zip(by_stamp, by_stamp[1:], ds) if d > 0]
    out.update(max_gap_s=ds[i], max_gap_at_s=(by_stamp[i][0] - lo_ns) / NS, max_arrival_gap_s=da[j],
               max_arrival_gap_at_t_s=round(win[j + 1][3], 3), max_implied_speed_mps=max(speeds, default=float("nan")),
               span_s=(by_stamp[-1][0] - by_stamp[0][0]) / NS)
    return out


def finish_restart(r: dict, soak: Soak, replans: list, planners: list, Loop, np, args, start: float, force: bool) -> None:
    """Fill in a kill's figures once its setpoint window is over and the restarted planner's trajectory came (or at
    the end of the run: then ``window_truncated`` says whether the window was cut short)."""
    rw, kw = r["restart_wall_ns"], r["kill_wall_ns"]
    lo = kw - int(args.kill_window_before_s * NS)
    hi = kw + int(args.kill_window_after_s * NS)
    with soak.lock:
        window_over = soak.last_sp is not None and soak.last_sp[0] >= hi
        trs = [tr for tr in soak.trajectories if tr["wall_ns"] >= rw]
        if not force and (not window_over or not trs):
            return
        sps = list(soak.setpoints)
    calls = [c.get("called_wall_ns") for c in replans if c.get("called_wall_ns", 0) >= rw]
    first_call = min(calls) if calls else None
    r["first_plan_call_after_s"] = None if first_call is None else round((first_call - rw) / NS, 3)
    # setpoint continuity through the kill (the server streams on; the planner is gone and back)
    g = setpoint_gaps(sps, lo, hi)
    g["window_s"] = [-args.kill_window_before_s, args.kill_window_after_s]
    g["window_truncated"] = not window_over
    g["expected_setpoints"] = round((min(hi, max((sp[0] for sp in sps), default=lo)) - lo) / NS * args.setpoint_rate_hz, 1)
    g["gap_limit_s"] = args.max_setpoint_gap_s
    g["gap_ok"] = g.get("max_gap_s", math.inf) <= args.max_setpoint_gap_s  # the server's stream (stamped when published)
    g["arrival_gap_ok"] = g.get("max_arrival_gap_s", math.inf) <= args.max_setpoint_gap_s  # and this client's delays
    r["setpoint_continuity"] = g
    after = [sp for sp in sps if sp[0] >= rw]
    if after:
        s = after[0]
        r["to_first_setpoint_s"] = round((s[0] - rw) / NS, 3)
        op = r["old_path"]
        if op is not None:
            loop = Loop(np.asarray(op["poses"]), op["stamp_ns"], op["slot_s"])
            p_old = loop.position_at(s[0])
            r["first_setpoint_from_old_loop_m"] = float(np.hypot(s[1] - p_old[0], s[2] - p_old[1]))
            until = first_call if first_call is not None else hi
            kept = [sp for sp in sps if kw <= sp[0] < until]
            if kept:
                d = [float(np.hypot(sp[1] - q[0], sp[2] - q[1])) for sp in kept for q in [loop.position_at(sp[0])]]
                r["setpoint_from_old_loop_max_m"] = max(d)
                r["old_loop_checked_s"] = (kept[-1][0] - kept[0][0]) / NS
    else:
        r["to_first_setpoint_s"] = None
    if trs:
        tr = trs[0]
        r["to_trajectory_s"] = round((tr["wall_ns"] - rw) / NS, 3)
        r["trajectory_unasked"] = first_call is None or tr["wall_ns"] < first_call
        op = r["old_path"]
        r["same_stamp"] = op is not None and tr["stamp_ns"] == op["stamp_ns"]
        if op is not None and len(op["poses"]) == len(tr["poses"]):
            r["pose_change_max_m"] = float(np.abs(np.asarray(op["poses"]) - np.asarray(tr["poses"])).max())
        r["trajectory_stamp"] = f"{tr['stamp_ns'] // NS}.{tr['stamp_ns'] % NS:09d}"
        if op is not None:
            r["old_trajectory_stamp"] = f"{op['stamp_ns'] // NS}.{op['stamp_ns'] % NS:09d}"
    else:
        r["to_trajectory_s"] = None
    r["done"] = True


def first_plan_t(replans: list, planner: int) -> float:
    """When planner process ``planner`` answered its first plan (soak seconds; inf: never)."""
    ts = [r["t_s"] + r.get("took_s", 0.0) for r in replans if r.get("planner") == planner and r.get("success")]
    return min(ts) if ts else float("inf")


def collect(soak, replans, restarts, stops, rss, planner_rss, planner_children_rss, planners, sensing, progress,
            state_dir: Path, args, server=None) -> dict:
    out: dict = {"progress": progress, "stops": stops}
    if soak is None:
        return out
    with soak.lock:
        counts = {k: dict(v) for k, v in soak.counts.items()}
        for kind, _ in soak.lost.values():
            counts[kind]["lost"] = counts[kind].get("lost", 0) + 1
        for k in counts:
            counts[k].setdefault("lost", 0)
        lost_times = sorted(t for _, t in soak.lost.values())
        out["requests"] = counts
        out["requests_lost_total"] = len(soak.lost)
        out["lost_first_times_s"] = [round(t, 2) for t in lost_times[:20]]
        out["latency_ms"] = {"p50": 1e3 * percentile(soak.latencies, 50), "p99": 1e3 * percentile(soak.latencies, 99),
                             "max": 1e3 * max(soak.latencies) if soak.latencies else float("nan"),
                             "max_at_s": round(soak.latency_max[1], 1)}
        out["inside_not_met_examples"] = soak.not_met_examples
        out["error_answer_examples"] = soak.error_examples
        sps = soak.setpoints
        span_s = (sps[-1][0] - sps[0][0]) / NS if len(sps) >= 2 else float("nan")
        out["setpoints"] = {"source": "trajectory_server", "received": len(sps), "steps_checked": soak.steps_checked,
                            "out_of_order": soak.out_of_order,
                            "max_implied_speed": soak.max_speed[1], "limit_mps": soak.v_max,
                            "jumps": soak.jumps[:50], "jump_count": len(soak.jumps), "longest_gap": soak.max_gap[1],
                            "longest_arrival_gap": soak.max_arrival_gap[1], "rate_hz_set": args.setpoint_rate_hz,
                            "rate_hz_measured": (len(sps) - 1) / span_s if len(sps) >= 2 and span_s > 0 else float("nan")}
        out["vehicle"] = {"poses_sent": soak.poses_sent, "max_tracking_error_m": soak.vehicle_err_max}
        out["trajectories_received"] = len(soak.trajectories)
    out["replans"] = {"calls": len(replans), "ok": sum(1 for r in replans if r.get("success")),
                      "switches": {k: sum(1 for r in replans if r.get("switch") == k)
                                   for k in ("first", "continuous", "discontinuous", "?")},
                      "users_not_confirmed": sum(1 for r in replans if not r.get("users_taken", True)),
                      "took_s_max": max((r.get("took_s", 0.0) for r in replans), default=float("nan")),
                      "failures": [{k: r.get(k) for k in ("t_s", "message", "planner")} for r in replans if not r.get("success")],
                      "records": [{k: v for k, v in r.items() if k != "called_wall_ns"} for r in replans]}
    out["restarts"] = [{k: v for k, v in r.items() if k not in ("old_path", "done", "last_setpoint_before")} for r in restarts]
    out["rss"] = {"sensing": rss_summary(rss["sensing"]), "sensing_children": rss_summary(rss["sensing_children"]),
                  "server": rss_summary(rss["server"]), "server_children": rss_summary(rss["server_children"]),
                  "planner": [rss_summary(s, first_plan_t(replans, i)) for i, s in enumerate(planner_rss)],
                  "planner_children": [rss_summary(s, first_plan_t(replans, i)) for i, s in enumerate(planner_children_rss)],
                  "samples": {"sensing": rss["sensing"], "planner": planner_rss, "server": rss["server"]}}
    tracebacks = {}
    for p in planners + [q for q in (sensing, server) if q is not None]:
        tracebacks[p.log.name] = p.text().count("Traceback")
    out["tracebacks_in_logs"] = tracebacks
    if server is not None:
        warns = [ln.strip() for ln in server.text().splitlines() if ln.startswith(("[WARN]", "[ERROR]"))]
        out["server_log"] = {"warnings": len(warns), "held_up_warnings": sum(1 for ln in warns if "since the previous one" in ln),
                             "first_warnings": [ln[:300] for ln in warns[:10]]}
    try:
        out["state_dir_files"] = sorted(str(p.relative_to(state_dir)) for p in state_dir.rglob("*"))
    except OSError:
        out["state_dir_files"] = []
    v = out["setpoints"]
    out["verdict"] = {"no_lost_answer": out["requests_lost_total"] == 0,
                      "no_duplicate": all(c["duplicates"] == 0 for c in counts.values()),
                      "no_jump_over_speed_limit": v["jump_count"] == 0,
                      "in_region_always_met": all(c["inside_not_met"] == 0 for c in counts.values()),
                      "sensing_rss_flat": out["rss"]["sensing"].get("flat"),
                      "planner_rss_flat": all(s.get("flat", True) for s in out["rss"]["planner"]),
                      "server_rss_flat": out["rss"]["server"].get("flat"),
                      "setpoint_gap_around_kills_ok": all((r.get("setpoint_continuity") or {}).get("gap_ok") for r in restarts)
                      if restarts else None,
                      "setpoint_arrival_gap_around_kills_ok": all((r.get("setpoint_continuity") or {}).get("arrival_gap_ok")
                                                                  for r in restarts) if restarts else None,
                      "restarts_restored": all(r.get("same_stamp") and r.get("trajectory_unasked") for r in restarts) if restarts else None,
                      "server_never_held_up": out.get("server_log", {}).get("held_up_warnings", 0) == 0}
    return out


def fmt(x, spec: str = ".2f") -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return format(x, spec) if isinstance(x, (int, float)) else str(x)


def print_table(res: dict) -> None:
    print("\nsoak results")
    if "error" in res:
        print(f"  ERROR: {res['error']}")
    if "requests" not in res:
        return
    print(f"  elapsed {fmt(res.get('elapsed_s'), '.0f')} s, speed limit {res['max_speed_mps']:g} m/s")
    print(f"  {'requests':<13} {'sent':>7} {'answered':>8} {'lost':>5} {'dup':>4} {'late':>4} {'unknown':>7} {'OK':>7} {'WARN':>5} "
          f"{'ERROR':>5} {'in D':>6} {'in D not met':>12}")
    for kind, c in res["requests"].items():
        print(f"  {kind:<13} {c['sent']:>7} {c['answered']:>8} {c['lost']:>5} {c['duplicates']:>4} {c['late']:>4} {c['unknown']:>7} "
              f"{c['ok']:>7} {c['warn']:>5} {c['error']:>5} {c['inside']:>6} {c['inside_not_met']:>12}")
    lat = res["latency_ms"]
    print(f"  answer latency p50 {fmt(lat['p50'], '.1f')} ms, p99 {fmt(lat['p99'], '.1f')} ms, "
          f"max {fmt(lat['max'], '.1f')} ms at {fmt(lat.get('max_at_s'), '.1f')} s")
    rp = res["replans"]
    print(f"  plans: {rp['ok']} of {rp['calls']} ok, switches {rp['switches']}, longest call {fmt(rp['took_s_max'], '.1f')} s, "
          f"users not confirmed {rp['users_not_confirmed']}, re-plans skipped (previous still running) "
          f"{res.get('replans_skipped_busy', 0)}")
    for f in rp["failures"][:10]:
        print(f"    failed at {fmt(f['t_s'], '.1f')} s (planner #{f['planner']}): {str(f['message'])[:160]}")
    sp = res["setpoints"]
    m = sp["max_implied_speed"] or {}
    g = sp["longest_gap"] or {}
    ga = sp.get("longest_arrival_gap") or {}
    print(f"  setpoints (trajectory server, {fmt(sp.get('rate_hz_set'), 'g')} Hz set, {fmt(sp.get('rate_hz_measured'), '.3f')} Hz "
          f"measured): {sp['received']} received, {sp['steps_checked']} steps checked, {sp['out_of_order']} out of order; "
          f"largest implied speed {fmt(m.get('speed_mps'))} m/s at {fmt(m.get('t_s'), '.1f')} s "
          f"(|dp| {fmt(m.get('dp_m'))} m in {fmt(m.get('dt_s'), '.3f')} s); longest gap {fmt(g.get('dt_s'), '.3f')} s by stamp "
          f"at {fmt(g.get('t_s'), '.1f')} s, {fmt(ga.get('dt_s'), '.3f')} s by arrival at {fmt(ga.get('t_s'), '.1f')} s")
    print(f"  jumps over the speed limit: {sp['jump_count']}")
    for j in sp["jumps"][:10]:
        print(f"    at {j['t_s']:.1f} s (stamp {j['stamp']}): |dp| {j['dp_m']:.2f} m in {j['dt_s']:.3f} s = {j['speed_mps']:.1f} m/s")
    for r in res["restarts"]:
        c = r.get("setpoint_continuity") or {}
        w = c.get("window_s") or [None, None]
        print(f"  kill at {fmt(r.get('kill_t_s'), '.1f')} s, restart at {r['t_s']:.1f} s (planner #{r['planner']}, during a plan "
              f"call: {fmt(r['during_plan_call'])}): setpoints from {fmt(w[0], 'g')} s to +{fmt(w[1], 'g')} s around the kill"
              f"{' (window cut short by the end)' if c.get('window_truncated') else ''}: {c.get('setpoints', 0)} received "
              f"({fmt(c.get('expected_setpoints'), 'g')} expected), largest gap {fmt(c.get('max_gap_s'), '.3f')} s by stamp, "
              f"{fmt(c.get('max_arrival_gap_s'), '.3f')} s by arrival at {fmt(c.get('max_arrival_gap_at_t_s'), '.1f')} s (limit "
              f"{fmt(c.get('gap_limit_s'), 'g')} s: stamps {'ok' if c.get('gap_ok') else 'OVER'}, arrival "
              f"{'ok' if c.get('arrival_gap_ok') else 'OVER'}), largest implied speed {fmt(c.get('max_implied_speed_mps'))} m/s; "
              f"setpoints from the kill to the next plan call at most {fmt(r.get('setpoint_from_old_loop_max_m'), '.3f')} m "
              f"from the old loop ({fmt(r.get('old_loop_checked_s'), '.1f')} s checked); "
              f"trajectory after {fmt(r.get('to_trajectory_s'))} s (unasked: {fmt(r.get('trajectory_unasked'))}), "
              f"same stamp: {fmt(r.get('same_stamp'))}, pose change {fmt(r.get('pose_change_max_m'))} m; "
              f"processes of the killed planner's group left after 0.2 s: {r['orphans_after_kill']}, after 3 s: "
              f"{r['orphans_after_3s']}; next plan call {fmt(r.get('first_plan_call_after_s'))} s after the restart: "
              f"{(r.get('next_plan') or {}).get('switch', '-')} switch")
    print(f"  {'RSS [MB]':<22} {'first':>7} {'base':>7} {'max':>7} {'last':>7} {'growth':>7} {'MB/h':>7} {'flat':>5}"
          "   (base: first sample after the process's first plan; growth = last - base)")
    rows = [("sensing", res["rss"]["sensing"]), ("sensing children", res["rss"]["sensing_children"]),
            ("trajectory_server", res["rss"]["server"])]
    rows += [("trajectory_server children", res["rss"]["server_children"])] if res["rss"]["server_children"].get("max_mb") else []
    rows += [(f"planner #{i}", s) for i, s in enumerate(res["rss"]["planner"])]
    rows += [(f"planner #{i} children", s) for i, s in enumerate(res["rss"]["planner_children"]) if s.get("max_mb")]
    for name, s in rows:
        if s.get("samples"):
            print(f"  {name:<22} {s['first_mb']:>7.1f} {s['baseline_mb']:>7.1f} {s['max_mb']:>7.1f} {s['last_mb']:>7.1f} "
                  f"{s['growth_mb']:>7.1f} "
                  f"{fmt(s['slope_mb_per_h'], '.1f'):>7} {fmt(s['flat']):>5}")
    print(f"  vehicle_pose: {res['vehicle']['poses_sent']} sent, max tracking error {res['vehicle']['max_tracking_error_m']:.2f} m")
    sl = res.get("server_log") or {}
    print(f"  trajectory_server WARN/ERROR lines: {sl.get('warnings', '-')} (stream held up: {sl.get('held_up_warnings', '-')})")
    for ln in sl.get("first_warnings", [])[:5]:
        print(f"    {ln[:200]}")
    print(f"  state_dir files: {res.get('state_dir_files')}; tracebacks in logs: {res.get('tracebacks_in_logs')}")
    print("  node stops: " + "; ".join(f"{s.get('node')} {s.get('how')} -> exit {s.get('exit_code')}" for s in res["stops"]))
    print(f"  verdict: {res['verdict']}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration-s", type=float, default=1800.0, help="length of the soak after the first plan")
    parser.add_argument("--minutes", type=float, default=None, help="length of the soak in minutes (overrides --duration-s)")
    parser.add_argument("--replan-every-s", type=float, default=20.0, help="period of the re-plans (users moving)")
    parser.add_argument("--rate-hz", type=float, default=50.0, help="requests per second, both kinds together")
    parser.add_argument("--kill-every-s", type=float, default=600.0, help="period of the planner kills (0: none)")
    parser.add_argument("--kill-offset-s", type=float, default=None,
                        help="kills at offset + k * period (default: half a re-plan period, between two re-plans)")
    parser.add_argument("--pose-rate-hz", type=float, default=20.0, help="rate of vehicle_pose")
    parser.add_argument("--setpoint-rate-hz", type=float, default=None,
                        help="the trajectory server's setpoint_rate_hz (default: config/trajectory_server.yaml's)")
    parser.add_argument("--max-setpoint-gap-s", type=float, default=None,
                        help="largest gap allowed between setpoints around a kill (default 2.5 periods: 0.25 s at 10 Hz)")
    parser.add_argument("--kill-window-before-s", type=float, default=5.0, help="setpoint gaps checked from this before a kill")
    parser.add_argument("--kill-window-after-s", type=float, default=30.0, help="... to this after it")
    parser.add_argument("--rss-every-s", type=float, default=10.0)
    parser.add_argument("--progress-every-s", type=float, default=30.0)
    parser.add_argument("--lost-after-s", type=float, default=5.0, help="a request not answered within this is lost")
    parser.add_argument("--drift-m", type=float, default=3.0, help="how far each user moves per re-plan")
    parser.add_argument("--max-offset-m", type=float, default=40.0, help="how far a user may drift from its start")
    parser.add_argument("--speed-rel-tol", type=float, default=1e-3, help="relative tolerance of the setpoint speed check")
    parser.add_argument("--speed-abs-tol-m", type=float, default=0.05, help="absolute tolerance of a setpoint step [m]")
    parser.add_argument("--plan-timeout-s", type=float, default=150.0, help="longest wait for a planner/plan answer")
    parser.add_argument("--startup-timeout-s", type=float, default=60.0)
    parser.add_argument("--state-dir-param", action=argparse.BooleanOptionalAction, default=True,
                        help="pass -p state_dir:=<temporary folder> to the planner")
    parser.add_argument("--source", default=str(ROOT), help="checkout the nodes run from (default: the venv's console scripts)")
    parser.add_argument("--log-dir", default=None, help="node logs (default: the temporary folder)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", default=str(ROOT / "bench" / "soak_results.json"))
    args = parser.parse_args(argv)
    if args.kill_offset_s is None:
        args.kill_offset_s = args.replan_every_s / 2.0
    if args.minutes is not None:
        args.duration_s = 60.0 * args.minutes
    if args.setpoint_rate_hz is None:
        args.setpoint_rate_hz = server_rate_hz()
    if args.max_setpoint_gap_s is None:
        args.max_setpoint_gap_s = 2.5 / args.setpoint_rate_hz
    res = run(args)
    print_table(res)
    Path(args.output).write_text(json.dumps(res, indent=1, default=str))
    print(f"results: {args.output}")
    v = res.get("verdict", {})
    return 0 if ("error" not in res and v.get("no_lost_answer") and v.get("no_jump_over_speed_limit")
                 and v.get("setpoint_gap_around_kills_ok") is not False) else 1


if __name__ == "__main__":
    sys.exit(main())
