"""A wait-set loop that runs a fixed set of nodes' callbacks: the executor of every node here.

rclpy's executors pay for their generality on every message: each wake-up rebuilds a wait set
from every node's entities, wraps each ready callback in a Task and a coroutine, and takes one
message per subscription before waiting again (``tools/bench.sh executors`` measures them). The
nodes of this system need none of that: one thread, plain callbacks, no futures. This loop

- builds the rcl wait set once and rebuilds it only when a node's entities change (looked at
  once per ``check_period``, 1 s: an entity created later, say a /clock subscription when
  ``use_sim_time`` is switched on, is served within a second);
- waits on it; then fires ready timers and takes from each ready subscription every message
  already queued (at most ``max_batch``), in order, calling its callback directly with each;
- serves the services and the waitables once per ``check_period`` too, in a wait set of their
  own: the services are the parameter services rclpy gives every node (7 per node, 21 in the
  composed graph: a ``ros2 param`` request is answered within ``check_period``), the waitables
  the QoS event handlers it gives each publisher and subscription (26 in the composed graph,
  whose only job is to log an incompatible peer). In every wake-up the waitables cost more than
  the rest of the wait together, and the services more than half of it (measured 130 against
  50 µs per wake-up with and without them in the wait set).

Every message is taken and delivered once, in the order its subscription queued it; timers and
the other subscriptions get their turn at least every ``max_batch`` messages.

**Deferred inputs** (:meth:`WaitSetExecutor.defer`): a subscription whose messages nobody needs
at once (the composed graph's chassis stream: its tyre measurements matter to the fusion only at
the next road step) need not wake the loop for each message. It is left out of the wait set and
drained, every message queued, first thing in each wake-up the loop makes for anything else, and
at the latest ``period`` seconds after its last drain; while its ``needed()`` says a consumer
waits for it (the fusion holding a road step until the tyre stream reaches its stamp), it is in
the wait set as any other. At 120 input messages per second, one wake-up per message was most of
the composed graph's CPU: each one ran its callbacks from cold caches.
**Idle work** (:meth:`WaitSetExecutor.add_idle_work`): work that has a due time of its own in the
data and may be done earlier when the loop has nothing else to do (the estimator's pending brush
fit, vehicle_dynamics_estimator.pending_fit). While some is pending the loop does not sleep: it
looks at the wait set without blocking and, when nothing is ready, runs one slice (a brush-fit
slice: 0.6 ms median, 2.5 ms at most),
so a message that arrives meanwhile waits at most a slice.
Clients (whose responses complete futures) are not served: :meth:`add_node` refuses a node with
one. Shutdown of the context (SIGINT, SIGTERM, ``rclpy.shutdown``) ends :meth:`spin` with
``ExternalShutdownException``, as rclpy's executors do.
"""
from __future__ import annotations

import time


class WaitSetExecutor:
    def __init__(self, context=None, max_batch: int = 100, check_period: float = 1.0):
        import rclpy
        from rclpy.guard_condition import GuardCondition
        from rclpy.signals import SignalHandlerGuardCondition
        self.context = context or rclpy.get_default_context()
        self.max_batch = max_batch
        self.check_period = check_period
        self._next_check = 0.0
        self.nodes: list = []
        self._wake = GuardCondition(None, None, context=self.context)
        self._sigint = SignalHandlerGuardCondition(self.context)
        self._shut_down = False         # set by the context's shutdown: cheaper to read than context.ok()
        self.context.on_shutdown(self._on_shutdown)
        self._key = None
        self._plan = self._wait_set = self._waitables = self._waitable_set = None
        self._deferred_topics: dict = {}          # topic -> (period s, needed() or None)
        self._deferred: list = []                  # [(subscription, with_info, period, needed)]
        self._next_drain = 0.0
        self._idle: list = []                      # [(pending() -> bool, run_slice())]

    def _on_shutdown(self) -> None:
        self._shut_down = True
        self._wake.trigger()

    def add_idle_work(self, pending, run_slice) -> None:
        """Run ``run_slice()`` whenever a look at the wait set finds nothing ready and
        ``pending()`` says there is work (module doc)."""
        self._idle.append((pending, run_slice))

    def defer(self, topic: str, period: float, needed=None) -> None:
        """Take ``topic``'s messages in the loop's other wake-ups and at least every ``period``
        seconds, not one wake-up each; in the wait set while ``needed()`` is true (module doc)."""
        if not period > 0:
            raise ValueError(f'defer {topic}: period must be positive, got {period}')
        self._deferred_topics[topic] = (float(period), needed)
        self._key, self._next_check = None, 0.0

    def add_node(self, node) -> None:
        if node.context is not self.context:
            raise ValueError(f'node {node.get_name()} belongs to another context')
        if any(True for _ in node.clients):
            raise ValueError(f'node {node.get_name()} has service clients, which the wait-set loop does not serve')
        if node not in self.nodes:
            self.nodes.append(node)
            self._next_check = 0.0
            self._wake.trigger()

    def remove_node(self, node) -> None:
        if node in self.nodes:
            self.nodes.remove(node)
            self._next_check = 0.0
            self._wake.trigger()

    def get_nodes(self) -> list:
        return list(self.nodes)

    def spin(self) -> None:
        """Run callbacks until the context shuts down."""
        from rclpy.executors import ExternalShutdownException
        while self.context.ok():
            self.spin_once()
        raise ExternalShutdownException()

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Wait (at most ``timeout_sec``; None: until something is ready) and run what is ready."""
        from rclpy.exceptions import InvalidHandle
        now = time.monotonic()
        if now >= self._next_check:
            self._next_check = now + self.check_period
            self._refresh()
            self._serve_slow()
        # wake up for the next check and the next drain of a deferred input at the latest
        wake_at = min(self._next_check, self._next_drain) if self._deferred else self._next_check
        timeout_ns = int(max(wake_at - time.monotonic(), 0.0) * 1e9)
        if timeout_sec is not None:
            timeout_ns = min(timeout_ns, int(timeout_sec * 1e9))
        idle = next((run for pending, run in self._idle if pending()), None)
        if idle is not None:
            timeout_ns = 0
        wait_set, (subscriptions, timers, _) = self._wait_set, self._plan
        wait_set.clear_entities()
        try:
            for sub, _ in subscriptions:
                wait_set.add_subscription(sub.handle)
            for sub, _, _, needed in self._deferred:
                if needed is not None and needed():
                    wait_set.add_subscription(sub.handle)
            for timer in timers:
                wait_set.add_timer(timer.handle)
            wait_set.add_guard_condition(self._wake.handle)
            wait_set.add_guard_condition(self._sigint.handle)
        except InvalidHandle:   # an entity destroyed since the plan was made
            self._key, self._next_check = None, 0.0
            return
        wait_set.wait(timeout_ns)
        if not self.context.ok():
            return
        try:
            if self._deferred:
                self._drain_deferred()
            if not self._run_ready(wait_set, subscriptions, timers) and idle is not None:
                idle()
        except Exception:
            if self.context.ok():
                raise
            # shut down (SIGINT, SIGTERM) in the middle of a callback: its publishers are gone

    def _run_ready(self, wait_set, subscriptions, timers) -> bool:
        """Fire the ready timers and take the ready subscriptions' messages; whether any was ready."""
        timers_ready = wait_set.get_ready_entities('timer')
        if timers_ready:
            for timer in timers:
                if timer.handle.pointer in timers_ready and timer.handle.is_timer_ready():
                    timer.handle.call_timer()
                    timer.callback()
        ready = wait_set.get_ready_entities('subscription')
        if ready:
            for sub, with_info in subscriptions:
                if sub.handle.pointer in ready and not self._take_queued(sub, with_info):
                    break
        return bool(timers_ready or ready)

    def _drain_deferred(self) -> None:
        """Every queued message of each deferred input (at most ``max_batch`` each), in order."""
        period = min(entry[2] for entry in self._deferred)
        self._next_drain = time.monotonic() + period
        for sub, with_info, _, _ in self._deferred:
            if not self._take_queued(sub, with_info):
                return

    def _take_queued(self, sub, with_info: bool) -> bool:
        """Take and deliver the messages queued on ``sub`` (at most ``max_batch``), in order; False
        when the context was shut down before or meanwhile (the rest is left in the queue). The
        context is asked once per call; per message a flag its shutdown callbacks set is read
        (``context.ok()`` costs 4 µs). A shutdown that bypasses the callbacks (rclpy's own signal
        handler calls rcl_shutdown directly; the nodes here use friction_io.spin's) is seen at the
        next subscription, and a callback that fails for it meanwhile is not an error, see
        :meth:`spin_once`."""
        if not self.context.ok():       # shut down without its callbacks (rclpy's signal handler)
            return False
        take, callback, msg_type, raw = sub.handle.take_message, sub.callback, sub.msg_type, sub.raw
        for _ in range(self.max_batch):
            if self._shut_down:
                return False
            taken = take(msg_type, raw)
            if taken is None:
                break
            if with_info:
                callback(*taken)
            else:
                callback(taken[0])
        return True

    def _refresh(self) -> None:
        """Remake the wait sets when a node's entities have changed."""
        entities = tuple(tuple(getattr(node, kind)) for node in self.nodes
                         for kind in ('subscriptions', 'timers', 'services', 'waitables'))
        key = tuple(map(id, (e for group in entities for e in group)))
        if key != self._key:
            self._plan, self._wait_set, self._waitables, self._waitable_set = self._make_wait_sets()
            self._key = key
            self._next_drain = 0.0

    def _make_wait_sets(self):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.subscription import Subscription
        from rclpy.waitable import NumberOfEntities
        subscriptions, timers, services, waitables = [], [], [], []
        deferred = []
        for node in self.nodes:
            for sub in node.subscriptions:
                with_info = sub._callback_type is Subscription.CallbackType.WithMessageInfo
                if sub.topic_name in self._deferred_topics:
                    deferred.append((sub, with_info, *self._deferred_topics[sub.topic_name]))
                else:
                    subscriptions.append((sub, with_info))
            timers += list(node.timers)
            services += list(node.services)
            waitables += list(node.waitables)
        self._deferred = deferred
        handle = self.context.handle
        wait_set = _rclpy.WaitSet(len(subscriptions) + len(deferred), 2, len(timers), 0, 0, 0, handle)
        count = NumberOfEntities()
        for waitable in waitables:
            count += waitable.get_num_entities()
        waitable_set = _rclpy.WaitSet(count.num_subscriptions, count.num_guard_conditions,
                                      count.num_timers, count.num_clients,
                                      count.num_services + len(services), count.num_events, handle)
        return (subscriptions, timers, services), wait_set, waitables, waitable_set

    def _serve_slow(self) -> None:
        """Answer the service requests and run the waitables that are ready now (no waiting)."""
        from rclpy.exceptions import InvalidHandle
        services = self._plan[2]
        if not (self._waitables or services):
            return
        wait_set = self._waitable_set
        wait_set.clear_entities()
        try:
            for srv in services:
                wait_set.add_service(srv.handle)
            for waitable in self._waitables:
                waitable.add_to_wait_set(wait_set)
        except InvalidHandle:
            self._key = None
            return
        wait_set.wait(0)
        ready = wait_set.get_ready_entities('service')
        for srv in services:
            if srv.handle.pointer in ready:
                while True:           # every request queued since the last look
                    request, header = srv.handle.service_take_request(srv.srv_type.Request)
                    if header is None:
                        break
                    srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
        for waitable in self._waitables:
            if waitable.is_ready(wait_set):
                _run_coroutine(waitable.execute(waitable.take_data()))

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        self.nodes.clear()
        self._wake.trigger()
        return True


def _run_coroutine(coroutine) -> None:
    """Run a coroutine that awaits nothing pending (a waitable's execute) to its end."""
    if coroutine is None:
        return
    try:
        coroutine.send(None)
    except StopIteration:
        return
    coroutine.close()
    raise RuntimeError('a waitable awaited something the wait-set loop cannot complete')
