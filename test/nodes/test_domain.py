"""A free ROS domain id from the DDS ports in use (``domain.py``)."""
from __future__ import annotations

import socket

from uav_isac_ros.nodes.domain import MAX_DOMAIN_ID, domain_in_use, free_domain_id


def test_a_bound_participant_port_marks_its_domain_in_use_and_the_search_skips_it():
    d = free_domain_id(seed=40)
    assert 1 <= d <= MAX_DOMAIN_ID and not domain_in_use(d)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", 7410 + 250 * d + 2))  # participant 1's discovery port
        assert domain_in_use(d)
        assert free_domain_id(seed=d - 1) != d
