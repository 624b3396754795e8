"""Topics handed over inside one process (``friction_fusion graph``: the composed graph).

When nodes share a process, a message one of them publishes for another needs no DDS round trip
(serialise, loopback, deserialise, an executor wake-up per message): the producer calls the
consumer's callback with the message object it has just built, in its own callback, so the
consumer sees every message once and in the order it was published. Observers outside the
process (a recorder, a braking controller, ``ros2 topic echo``) still get it over DDS whenever
one is matched; with nobody matched the message is not serialised at all, which loses nothing a
volatile topic would have kept.

Nodes speak field dicts (the cores' own currency, friction_io.convert) at both ends:

- :func:`create_publisher` gives a publisher whose ``publish_fields(fields, stamp_ns, frame_id)``
  serialises the fields (friction_io.cdr, no rclpy message object) only when a DDS reader is
  matched (nobody listening: nothing serialised, as a volatile topic would have dropped it
  anyway), and on a handed-over topic
  feeds every in-process consumer the fields as the message would carry them
  (:func:`friction_io.convert.carried_fields`: the dict a consumer in another process would
  read, without the message object);
- :func:`create_subscription` calls its callback with a field dict: in process on a
  handed-over topic (no DDS subscription: its node is fed only in process, never twice), else
  from a raw DDS subscription decoded by friction_io.cdr (no rclpy message object either). A
  message that does not decode is counted (``malformed`` of the callback wrapper,
  :func:`malformed_count`) and logged, never passed on.

Without a :class:`Handover` (``None``, a node in a process of its own) only the in-process part
is missing.

Nothing here imports rclpy at module level.
"""
from __future__ import annotations

import math
import time
from typing import Callable, Iterable

from .convert import carried_fields, to_rclpy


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


class FieldsPublisher:
    """An rclpy publisher that is given field dicts (``publish_fields``) and serializes them
    (friction_io.cdr's encoder, no rclpy message object; a class it has no plan for is built as
    an rclpy message) only when a DDS reader is matched.

    Whether one is matched is asked of the middleware at most every ``observer_check_period``
    (0.1 s) and whenever :meth:`get_subscription_count` is called, not for every message: the
    question costs 2.9 µs, more than half of what building a tyre message's in-process fields costs
    (``carried_fields``, 5.4 µs; timeit, 2-core dev VM, 2026-12-20). A reader matched since the
    last look (in this process's graph or another: every node publishes through this class) misses
    at most that period's messages, as it misses every message published before its match on
    these volatile topics.
    """

    observer_check_period = 0.1     # [s]

    def __init__(self, publisher, msg_type):
        from .cdr import encoder
        self.publisher = publisher
        self.msg_type = msg_type
        self.encode = encoder(msg_type)
        self._observers = 0
        self._next_check = -math.inf

    def __getattr__(self, name):
        """Everything else an rclpy Publisher offers (topic_name, wait_for_all_acked, ...)."""
        return getattr(self.publisher, name)

    def get_subscription_count(self) -> int:
        """The DDS readers matched now (asked of the middleware; also what publish_fields goes by
        until the next look)."""
        self._observers = self.publisher.get_subscription_count()
        self._next_check = time.monotonic() + self.observer_check_period
        return self._observers

    def observed(self) -> bool:
        """Whether a DDS reader was matched at the last look, looking again when it is due."""
        if time.monotonic() >= self._next_check:
            self.get_subscription_count()
        return self._observers > 0

    def publish_fields(self, fields, stamp_ns=None, frame_id: str = '') -> None:
        if self.observed():
            if self.encode is not None:
                self.publisher.publish(self.encode(fields, stamp_ns, frame_id))
            else:
                self.publisher.publish(to_rclpy(self.msg_type, fields, stamp_ns, frame_id))


class HandedOverPublisher(FieldsPublisher):
    """A publisher on a handed-over topic: DDS for observers outside the process (when any is
    matched), then every in-process consumer with the same field dict, as the message carries it.

    DDS first: what observers get is serialised before a consumer could touch the fields. A
    consumer that raises is logged (throttled) by its node and counted in ``consumer_errors``;
    it neither kills the producer nor keeps the message from the other consumers, as a
    separate process would not.
    """

    def __init__(self, publisher, msg_type, consumers: list):
        super().__init__(publisher, msg_type)
        self.consumers = consumers
        self.consumer_errors = 0

    def publish_fields(self, fields, stamp_ns=None, frame_id: str = '') -> None:
        super().publish_fields(fields, stamp_ns, frame_id)
        if self.consumers:
            self._feed(carried_fields(self.msg_type, fields, stamp_ns, frame_id))

    def _feed(self, carried: dict) -> None:
        for callback, node in self.consumers:
            try:
                callback(carried)
            except Exception as exc:  # noqa: BLE001 - a node never dies on a message
                self.consumer_errors += 1
                node.get_logger().error(f'{self.topic_name}: in-process consumer failed, message '
                                        f'dropped there: {exc!r}', throttle_duration_sec=5.0)


class _DecodingCallback:
    """The callback of a raw DDS subscription: bytes -> fields (friction_io.cdr) -> the node's
    callback; a message that does not decode is counted and logged, not passed on."""

    def __init__(self, node, msg_type, topic: str, callback: Callable):
        from .cdr import decoder
        self.node, self.topic, self.callback = node, topic, callback
        self.decode = decoder(msg_type)
        self.malformed = 0

    def __call__(self, data) -> None:
        try:
            fields = self.decode(data)
        except ValueError as exc:          # MalformedMessage, or a fallback's own error
            self.malformed += 1
            self.node.get_logger().error(f'{self.topic}: malformed message dropped ({exc}); '
                                         f'{self.malformed} so far', throttle_duration_sec=5.0)
            return
        self.callback(fields)


def create_publisher(node, msg_type, topic: str, qos, handover: Handover | None = None):
    """A :class:`FieldsPublisher` of ``node`` on ``topic``, handing the fields over in process too
    (:class:`HandedOverPublisher`) when ``handover`` names the topic."""
    publisher = node.create_publisher(msg_type, topic, qos)
    if handover is None or topic not in handover.topics:
        return FieldsPublisher(publisher, msg_type)
    return HandedOverPublisher(publisher, msg_type, handover.consumers(topic))


def create_subscription(node, msg_type, topic: str, callback: Callable, qos,
                        handover: Handover | None = None):
    """``callback(fields)`` for every message on ``topic``: a raw DDS subscription of ``node``
    decoded to fields (returned), or, when ``handover`` names the topic, ``callback`` registered
    as its in-process consumer and no DDS subscription (returns None)."""
    if handover is None or topic not in handover.topics:
        return node.create_subscription(msg_type, topic, _DecodingCallback(node, msg_type, topic, callback),
                                        qos, raw=True)
    handover.add_consumer(topic, callback, node)
    return None


def take_queued(subscription) -> int:
    """Deliver the messages already queued on a subscription of :func:`create_subscription`
    now, in order, outside the executor's turn (None, a handed-over topic: its messages arrive in
    process, nothing queues). For an input that must be seen before another one is processed
    (the classifier takes the fusion's road-type evidence before each road measurement): an
    executor serves a subscription with a deep queue in batches, and a message on another one
    would wait for the whole batch. Returns how many were delivered."""
    if subscription is None:
        return 0
    handle, callback, msg_type = subscription.handle, subscription.callback, subscription.msg_type
    delivered = 0
    while True:
        taken = handle.take_message(msg_type, subscription.raw)
        if taken is None:
            return delivered
        callback(taken[0])
        delivered += 1


def malformed_count(node) -> int:
    """Messages the node's field subscriptions (:func:`create_subscription`) could not decode."""
    return sum(getattr(sub.callback, 'malformed', 0) for sub in node.subscriptions)
