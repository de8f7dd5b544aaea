"""Nodes on separate hosts: planner, sensing node and ground station in three Linux network namespaces.

Each namespace has its own network stack (interfaces, addresses, routes); they are joined by veth
links to a bridge in a fourth namespace, like three machines on one switch. DDS discovery runs over
those links (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, multicast routed to the link), and Fast DDS
is limited to UDPv4 (``FASTDDS_BUILTIN_TRANSPORTS``) so that no shared-memory shortcut between
processes of this machine can carry the data. The ground station (``examples/ground_station.py``,
the script users copy) publishes the scenario, plans, queries both services and audits the region;
the bridge's counters show the traffic crossed the links. Needs root and ``ip``; skips otherwise.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys

import pytest

from .rostest_utils import BIN, PARAMS, ROOT

ROLES = ("planner", "sensing", "station")


def _skip_reason() -> str:
    if not sys.platform.startswith("linux"):
        return "needs Linux network namespaces"
    if os.geteuid() != 0:
        return "needs root (ip netns)"
    if shutil.which("ip") is None:
        return "needs the ip command (iproute2)"
    return ""


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)


class Lan:
    """Three namespaces on a bridge: ``ns[role]``, address 10.77.0.(i+1)/24, multicast routed to the link."""

    def __init__(self, tag: str):
        self.hub = f"{tag}hub"
        self.ns = {role: f"{tag}{letter}" for role, letter in zip(ROLES, "psg")}
        self.created: list[str] = []

    def up(self) -> str:
        """Build the network; '' or the reason it could not be built."""
        for name in (self.hub, *self.ns.values()):
            r = _ip("netns", "add", name)
            if r.returncode:
                return f"ip netns add failed: {r.stderr.strip()}"
            self.created.append(name)
        steps = [("-n", self.hub, "link", "add", "br0", "type", "bridge"), ("-n", self.hub, "link", "set", "br0", "up")]
        for i, (role, ns) in enumerate(self.ns.items()):
            dev, peer = f"{ns}v", f"{ns}h"
            steps += [("link", "add", dev, "type", "veth", "peer", "name", peer), ("link", "set", dev, "netns", ns),
                      ("link", "set", peer, "netns", self.hub), ("-n", self.hub, "link", "set", peer, "master", "br0", "up"),
                      ("-n", ns, "link", "set", "lo", "up"), ("-n", ns, "addr", "add", f"10.77.0.{i + 1}/24", "dev", dev),
                      ("-n", ns, "link", "set", dev, "up"), ("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)]
        for step in steps:
            r = _ip(*step)
            if r.returncode:
                return f"ip {' '.join(step)} failed: {r.stderr.strip()}"
        return ""

    def bytes_through(self, role: str) -> int:
        """Bytes the bridge port of ``role`` carried (both directions)."""
        r = _ip("-n", self.hub, "-s", "-j", "link", "show", f"{self.ns[role]}h")
        stats = json.loads(r.stdout)[0]["stats64"]
        return int(stats["rx"]["bytes"]) + int(stats["tx"]["bytes"])

    def down(self) -> None:
        for name in reversed(self.created):
            _ip("netns", "del", name)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", FASTDDS_BUILTIN_TRANSPORTS="UDPv4", PYTHONUNBUFFERED="1")
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)  # the deprecated variable would override the discovery range
    return env


def test_planner_sensing_and_ground_station_on_three_network_stacks(tmp_path):
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    lan = Lan(f"u{os.getpid() % 100000}")
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    try:
        reason = lan.up()
        if reason:
            pytest.skip(f"cannot build the network namespaces: {reason}")
        env = _env()
        for role, args in (("planner", ["-p", "max_iterations:=3"]), ("sensing", [])):
            logs[role] = tmp_path / f"{role}.log"
            with open(logs[role], "w") as fh:
                procs[role] = subprocess.Popen(["ip", "netns", "exec", lan.ns[role], str(BIN / role), "--ros-args",
                                                "--params-file", str(PARAMS), *args],
                                               stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
        station = subprocess.run(["ip", "netns", "exec", lan.ns["station"], sys.executable,
                                  str(ROOT / "examples" / "ground_station.py"), "--timeout", "60",
                                  "--plot", str(tmp_path / "plan.png")],
                                 capture_output=True, text=True, env=env, cwd=ROOT, timeout=240)
        text = {role: logs[role].read_text() for role in procs}
        assert station.returncode == 0, f"{station.stdout}\n{station.stderr}\n{text}"
        assert "plan: " in station.stdout and "check_region: pass" in station.stdout, station.stdout
        rows = [line.split() for line in station.stdout.splitlines() if line.strip()[:1] in "-0123456789" and
                len(line.split()) == 12]
        assert len(rows) == 9 and all(r[6] == "true" and r[10] == "true" for r in rows if r[11] == "true"), station.stdout
        for role in ROLES:  # every stack sent and received its share over its link
            assert lan.bytes_through(role) > 20_000, (role, lan.bytes_through(role))
    finally:  # every process stopped and the namespaces removed before any exit code is judged
        codes = {}
        try:
            for proc in procs.values():
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
            for role, proc in procs.items():
                try:
                    codes[role] = proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    codes[role] = proc.wait()
        finally:
            lan.down()
    for role, code in codes.items():
        assert code == 0, f"{role} exited with {code}:\n{logs[role].read_text()[-2000:]}"
