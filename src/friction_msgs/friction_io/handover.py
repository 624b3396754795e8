"""Topics handed over inside one process (``friction_fusion graph``: the composed graph).

When nodes share a process, a message one of them publishes for another needs no DDS round trip
(serialise, loopback, deserialise, an executor wake-up per message): the producer calls the
consumer's callback with the message object it has just built, in its own callback, so the
consumer sees every message once and in the order it was published. Observers outside the
process (a recorder, a braking controller, ``ros2 topic echo``) still get it over DDS whenever
one is matched; with nobody matched the message is not serialised at all, which loses nothing a
volatile topic would have kept.

Nodes ask for their publishers and subscriptions through :func:`create_publisher` and
:func:`create_subscription` with the process's :class:`Handover`; without one (``None``, a node
in a process of its own) they are the plain rclpy ones. A subscription to a handed-over topic
is no DDS subscription: its node is only fed in process, never twice.

Nothing here imports rclpy at module level.
"""
from __future__ import annotations

from typing import Callable, Iterable


class Handover:
    """The topics handed over in this process and, per topic, the consumers fed in process."""

    def __init__(self, topics: Iterable[str]):
        self.topics = frozenset(topics)
        self._consumers: dict[str, list] = {topic: [] for topic in self.topics}

    def consumers(self, topic: str) -> list:
        """The live list of (callback, node) consumers of a handed-over topic."""
        return self._consumers[topic]

    def add_consumer(self, topic: str, callback: Callable, node) -> None:
        self._consumers[topic].append((callback, node))

    def counts(self) -> dict[str, int]:
        """``{topic: consumers fed in process}``."""
        return {topic: len(consumers) for topic, consumers in self._consumers.items()}


class HandedOverPublisher:
    """A publisher on a handed-over topic: DDS for observers outside the process (when any is
    matched), then every in-process consumer with the same message object.

    DDS first: what observers get is serialised before a consumer could touch the message. A
    consumer that raises is logged (throttled) by its node and counted in ``consumer_errors``;
    it neither kills the producer nor keeps the message from the other consumers, as a
    separate process would not.
    """

    def __init__(self, publisher, consumers: list):
        self.publisher = publisher
        self.consumers = consumers
        self.consumer_errors = 0

    def __getattr__(self, name):
        """Everything else an rclpy Publisher offers (topic_name, wait_for_all_acked, ...)."""
        return getattr(self.publisher, name)

    def publish(self, msg) -> None:
        if self.publisher.get_subscription_count():
            self.publisher.publish(msg)
        for callback, node in self.consumers:
            try:
                callback(msg)
            except Exception as exc:  # noqa: BLE001 - a node never dies on a message
                self.consumer_errors += 1
                node.get_logger().error(f'{self.topic_name}: in-process consumer failed, message '
                                        f'dropped there: {exc!r}', throttle_duration_sec=5.0)


def create_publisher(node, msg_type, topic: str, qos, handover: Handover | None = None):
    """``node.create_publisher``, handing the messages over in process too when ``handover``
    names the topic."""
    publisher = node.create_publisher(msg_type, topic, qos)
    if handover is None or topic not in handover.topics:
        return publisher
    return HandedOverPublisher(publisher, handover.consumers(topic))


def create_subscription(node, msg_type, topic: str, callback: Callable, qos,
                        handover: Handover | None = None):
    """``node.create_subscription``; or, when ``handover`` names the topic, ``callback``
    registered as its in-process consumer and no DDS subscription (returns None)."""
    if handover is None or topic not in handover.topics:
        return node.create_subscription(msg_type, topic, callback, qos)
    handover.add_consumer(topic, callback, node)
    return None
