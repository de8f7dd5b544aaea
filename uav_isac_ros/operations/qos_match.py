"""Which publishers cannot reach a subscription, from the ROS graph: the warning the nodes' QoS event handlers gave.

The nodes carry no QoS event handlers (``nodes.base.QuietEvents``: with them Fast DDS' wait spun for seconds
whenever a process joined or left the domain), so a publisher whose QoS cannot match one of their subscriptions
would go unnoticed: the subscription silently receives nothing from it (a volatile ``users`` publisher, a
best-effort request publisher). The nodes read the graph instead (``get_publishers_info_by_topic``, every few
seconds) and log one warning per such publisher; this module is the rule.

DDS' request-offered rule, for the two policies that decide matching with the nodes' profiles: a publisher matches a
subscription only if it offers at least the reliability and the durability the subscription requests
(``best_effort`` < ``reliable``; ``volatile`` < ``transient_local`` < ``transient`` < ``persistent``). A policy the
graph shows as ``system_default``, ``best_available`` or ``unknown`` is not judged (no warning).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

RELIABILITY_RANK = {"best_effort": 0, "reliable": 1}
DURABILITY_RANK = {"volatile": 0, "transient_local": 1, "transient": 2, "persistent": 3}


@dataclass(frozen=True)
class Endpoint:
    """One side of a topic as the graph shows it: the node (its full name) and its QoS policies' names (lower case)."""

    node: str
    reliability: str
    durability: str


def unmatched_publishers(topic: str, subscription: Endpoint, publishers: Iterable[Endpoint]) -> list[str]:
    """One line per publisher of ``topic`` that cannot match ``subscription`` (module docstring), naming the topic,
    the publishing node, the policy, what it offers and what the subscription requests; [] when all match."""
    lines = []
    for pub in publishers:
        why = [f"{name} {offered} (the subscription requests {requested})"
               for name, rank, offered, requested in (("reliability", RELIABILITY_RANK, pub.reliability, subscription.reliability),
                                                      ("durability", DURABILITY_RANK, pub.durability, subscription.durability))
               if offered in rank and requested in rank and rank[offered] < rank[requested]]
        if why:
            lines.append(f"{topic}: the publisher of {pub.node} offers {' and '.join(why)}: {subscription.node} "
                         f"receives nothing from it")
    return lines
