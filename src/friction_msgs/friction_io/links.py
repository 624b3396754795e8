"""Matched endpoints of a node's topics, reported in its diagnostics, and the check built on them.

DDS discovery is asynchronous: a node that has just started (or restarted) is in the ROS graph
before its readers and writers have been matched with their peers, and a message published in
that gap is lost on a volatile topic. Every node of the system therefore reports, with each
diagnostics message, how many peers each of its publishers and subscriptions is matched with:

- ``matched_subscribers /topic``: readers its publisher on /topic has matched;
- ``matched_publishers /topic``: writers its subscription on /topic has matched.

A tool that must lose nothing (``friction_fusion replay --max-rate``) compares them with the
endpoint counts the ROS graph shows and starts only when every node has matched every peer the
graph knows of: :func:`unmatched_links`.

Nothing here imports rclpy at module level.
"""
from __future__ import annotations

from typing import Callable, Mapping

SUBSCRIBERS = 'matched_subscribers '
PUBLISHERS = 'matched_publishers '
# infrastructure topics every node has; their matching never gates the data flow
IGNORED_TOPICS = frozenset({'/rosout', '/parameter_events', '/diagnostics'})
NODE_KEY = 'node'


def link_counts(node) -> dict:
    """``{key: matched peers}`` for every data publisher and subscription of an rclpy node, and
    ``node``: its fully qualified name (two instances of one node type report apart)."""
    counts = {NODE_KEY: node.get_fully_qualified_name()}
    for pub in node.publishers:
        if pub.topic_name not in IGNORED_TOPICS:
            counts[SUBSCRIBERS + pub.topic_name] = pub.get_subscription_count()
    for sub in node.subscriptions:
        if sub.topic_name not in IGNORED_TOPICS:
            counts[PUBLISHERS + sub.topic_name] = sub.get_publisher_count()
    return counts


def unmatched_links(values: Mapping[str, str], count_subscribers: Callable[[str], int],
                    count_publishers: Callable[[str], int]) -> list[str]:
    """The links in one node's diagnostics ``values`` that have matched fewer peers than the ROS
    graph shows on their topic, as ``'/topic (matched m of n subscribers)'`` strings.

    ``count_subscribers``/``count_publishers`` give the graph's endpoint counts of a topic
    (``Node.count_subscribers``/``count_publishers`` of the observer).
    """
    missing = []
    for key, value in values.items():
        if key.startswith(SUBSCRIBERS):
            topic, kind, graph = key[len(SUBSCRIBERS):], 'subscribers', count_subscribers
        elif key.startswith(PUBLISHERS):
            topic, kind, graph = key[len(PUBLISHERS):], 'publishers', count_publishers
        else:
            continue
        try:
            matched = int(value)
            expected = graph(topic)
        except Exception:  # noqa: BLE001 - a foreign key that names no valid topic is not ours
            continue
        if matched < expected:
            missing.append(f'{topic} (matched {matched} of {expected} {kind})')
    return missing


def diagnostic_values(status) -> dict[str, str]:
    """A diagnostic_msgs/DiagnosticStatus's key/value pairs as a dict."""
    return {kv.key: kv.value for kv in status.values}


def reporter_id(status_name: str, values: Mapping[str, str]) -> str:
    """Who sent a diagnostics status: the node's name where it reports one, else the status name."""
    return values.get(NODE_KEY) or status_name
