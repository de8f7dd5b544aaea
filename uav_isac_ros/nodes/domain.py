"""A free ROS 2 domain id on this machine, for isolated test sessions, demos and benchmarks.

DDS (RTPS) participant ``p`` of domain ``d`` listens on the unicast ports
``7410 + 250*d + 2*p`` (discovery) and ``7411 + 250*d + 2*p`` (user data). A domain
is taken as free when none of the first few participants' ports is bound on this
machine. Plain sockets: nothing here imports ROS.
"""
from __future__ import annotations

import os
import socket

MAX_DOMAIN_ID = 101  # 0..101 keep the ports below 32768 (Linux ephemeral range) for 120 participants
_PARTICIPANTS_CHECKED = 4


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def domain_in_use(domain_id: int) -> bool:
    """Whether a DDS participant of ``domain_id`` seems to run on this machine."""
    base = 7410 + 250 * int(domain_id)
    return not all(_port_free(base + 2 * p + k) for p in range(_PARTICIPANTS_CHECKED) for k in (0, 1))


def free_domain_id(seed: int | None = None) -> int:
    """A domain id in 1..101 with no participant on this machine, starting the search at a
    position from ``seed`` (default: the process id), so concurrent sessions spread out."""
    start = (os.getpid() if seed is None else int(seed)) % MAX_DOMAIN_ID
    for k in range(MAX_DOMAIN_ID):
        d = 1 + (start + k) % MAX_DOMAIN_ID
        if not domain_in_use(d):
            return d
    return 1 + start


def isolated_env(domain_id: int | None = None) -> dict[str, str]:
    """A copy of the environment for ROS processes that see no one else: ``ROS_DOMAIN_ID`` = ``domain_id``
    (default a free one), discovery on this machine only, no static peers, unbuffered Python output."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(free_domain_id() if domain_id is None else int(domain_id))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    return env
