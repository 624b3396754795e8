"""A wait-set loop that runs a fixed set of nodes' callbacks: the executor of every node here.

rclpy's executors pay for their generality on every message: each wake-up rebuilds a wait set
from every node's entities, wraps each ready callback in a Task and a coroutine, and takes one
message per subscription before waiting again (``tools/bench.sh executors`` measures them). The
nodes of this system need none of that: one thread, plain callbacks, no futures. This loop

- builds the rcl wait set once and rebuilds it only when a node's entities change;
- waits on it; then fires ready timers, answers ready services (parameters), runs ready
  waitables (QoS events), and takes from each ready subscription every message already queued
  (at most ``max_batch``), in order, calling its callback directly with each.

Every message is taken and delivered once, in the order its subscription queued it; timers,
services and the other subscriptions get their turn at least every ``max_batch`` messages.
Clients (whose responses complete futures) are not served: :meth:`add_node` refuses a node with
one. Shutdown of the context (SIGINT, SIGTERM, ``rclpy.shutdown``) ends :meth:`spin` with
``ExternalShutdownException``, as rclpy's executors do.
"""
from __future__ import annotations


class WaitSetExecutor:
    def __init__(self, context=None, max_batch: int = 100):
        import rclpy
        from rclpy.guard_condition import GuardCondition
        from rclpy.signals import SignalHandlerGuardCondition
        self.context = context or rclpy.get_default_context()
        self.max_batch = max_batch
        self.nodes: list = []
        self._wake = GuardCondition(None, None, context=self.context)
        self._sigint = SignalHandlerGuardCondition(self.context)
        self.context.on_shutdown(self._wake.trigger)
        self._key = None
        self._wait_set = None
        self._plan = None

    def add_node(self, node) -> None:
        if node.context is not self.context:
            raise ValueError(f'node {node.get_name()} belongs to another context')
        if any(True for _ in node.clients):
            raise ValueError(f'node {node.get_name()} has service clients, which the wait-set loop does not serve')
        if node not in self.nodes:
            self.nodes.append(node)
            self._wake.trigger()

    def remove_node(self, node) -> None:
        if node in self.nodes:
            self.nodes.remove(node)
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
        timeout_ns = -1 if timeout_sec is None else int(timeout_sec * 1e9)
        wait_set, (subscriptions, timers, services, waitables) = self._current_wait_set()
        wait_set.clear_entities()
        try:
            for sub, _ in subscriptions:
                wait_set.add_subscription(sub.handle)
            for timer in timers:
                wait_set.add_timer(timer.handle)
            for srv in services:
                wait_set.add_service(srv.handle)
            wait_set.add_guard_condition(self._wake.handle)
            wait_set.add_guard_condition(self._sigint.handle)
            for waitable in waitables:
                waitable.add_to_wait_set(wait_set)
        except InvalidHandle:   # an entity destroyed since the plan was made
            self._key = None
            return
        wait_set.wait(timeout_ns)
        if not self.context.ok():
            return
        ready = wait_set.get_ready_entities('timer')
        if ready:
            for timer in timers:
                if timer.handle.pointer in ready and timer.handle.is_timer_ready():
                    timer.handle.call_timer()
                    timer.callback()
        ready = wait_set.get_ready_entities('service')
        if ready:
            for srv in services:
                if srv.handle.pointer in ready:
                    request, header = srv.handle.service_take_request(srv.srv_type.Request)
                    if header is not None:
                        srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
        for waitable in waitables:
            if waitable.is_ready(wait_set):
                _run_coroutine(waitable.execute(waitable.take_data()))
        ready = wait_set.get_ready_entities('subscription')
        if ready:
            batch = self.max_batch
            for sub, with_info in subscriptions:
                if sub.handle.pointer not in ready:
                    continue
                take, callback, msg_type, raw = sub.handle.take_message, sub.callback, sub.msg_type, sub.raw
                for _ in range(batch):
                    taken = take(msg_type, raw)
                    if taken is None:
                        break
                    if with_info:
                        callback(*taken)
                    else:
                        callback(taken[0])

    def _current_wait_set(self):
        """The rcl wait set and the entities it holds, remade when a node's entities changed."""
        entities = tuple(tuple(getattr(node, kind)) for node in self.nodes
                         for kind in ('subscriptions', 'timers', 'services', 'waitables'))
        key = tuple(map(id, (e for group in entities for e in group)))
        if key != self._key:
            self._plan, self._wait_set = self._make_wait_set()
            self._key = key
        return self._wait_set, self._plan

    def _make_wait_set(self):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.subscription import Subscription
        from rclpy.waitable import NumberOfEntities
        subscriptions, timers, services, waitables = [], [], [], []
        for node in self.nodes:
            subscriptions += [(sub, sub._callback_type is Subscription.CallbackType.WithMessageInfo)
                              for sub in node.subscriptions]
            timers += list(node.timers)
            services += list(node.services)
            waitables += list(node.waitables)
        count = NumberOfEntities(len(subscriptions), 2, len(timers), 0, len(services), 0)
        for waitable in waitables:
            count += waitable.get_num_entities()
        wait_set = _rclpy.WaitSet(count.num_subscriptions, count.num_guard_conditions, count.num_timers,
                                  count.num_clients, count.num_services, count.num_events,
                                  self.context.handle)
        return (subscriptions, timers, services, waitables), wait_set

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
