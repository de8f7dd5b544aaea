"""``operations/qos_match.py``: the publishers whose QoS cannot match a subscription (DDS' request-offered rule)."""
from __future__ import annotations

import pytest

from uav_isac_ros.operations.qos_match import Endpoint, unmatched_publishers

LATCHED = Endpoint("/planner", "reliable", "transient_local")  # the planner's ``users`` subscription
REQUESTS = Endpoint("/sensing", "reliable", "volatile")


def test_a_volatile_publisher_of_a_latched_topic_is_named_with_its_policy():
    lines = unmatched_publishers("/users", LATCHED, [Endpoint("/gs", "reliable", "volatile"),
                                                      Endpoint("/ok", "reliable", "transient_local")])
    assert lines == ["/users: the publisher of /gs offers durability volatile (the subscription requests "
                     "transient_local): /planner receives nothing from it"]


def test_a_best_effort_publisher_of_requests_and_both_policies_at_once():
    lines = unmatched_publishers("/detection_requests", REQUESTS, [Endpoint("/be", "best_effort", "volatile")])
    assert len(lines) == 1 and "reliability best_effort (the subscription requests reliable)" in lines[0]
    both = unmatched_publishers("/users", LATCHED, [Endpoint("/bad", "best_effort", "volatile")])
    assert len(both) == 1 and "reliability best_effort" in both[0] and " and durability volatile" in both[0]


@pytest.mark.parametrize("offer", [Endpoint("/a", "reliable", "transient_local"), Endpoint("/b", "reliable", "persistent"),
                                   Endpoint("/d", "unknown", "unknown"), Endpoint("/e", "best_available", "best_available"),
                                   Endpoint("/f", "system_default", "transient_local")])
def test_offers_at_least_the_request_or_unknown_policies_give_no_line(offer):
    """At least what is requested matches; a policy the graph does not name (system default, best available,
    unknown) is not judged. A best-effort, volatile subscription (``vehicle_pose``) matches every publisher."""
    assert unmatched_publishers("/users", LATCHED, [offer]) == []
    assert unmatched_publishers("/vehicle_pose", Endpoint("/x", "best_effort", "volatile"), [offer]) == []


def test_an_unknown_policy_is_skipped_but_the_other_one_is_judged():
    lines = unmatched_publishers("/users", LATCHED, [Endpoint("/c", "system_default", "volatile")])
    assert len(lines) == 1 and "durability volatile" in lines[0] and "reliability" not in lines[0]
    assert unmatched_publishers("/users", LATCHED, []) == []
