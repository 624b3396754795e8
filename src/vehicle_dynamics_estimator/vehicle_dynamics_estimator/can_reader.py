"""A python-can bus read in a thread of its own, woken on its owner's schedule, reopened when it
goes away (no ROS).

Each wake-up takes everything the bus has queued (``recv(0)`` until it is empty) and hands it to
``on_frames(list of msgs)``, then calls ``on_tick(read_ns)`` with the host's clock (time.time_ns)
read just before the queue was taken (every frame the kernel had stamped before it is in the
batch), which returns the seconds until the next wake-up (the bridge: just after its next
sample instant), or None when nothing is due. The thread
thus wakes at its owner's rate, not once per frame, however busy the bus. After a wake-up without
frames and with nothing due (a silent bus) it blocks in ``recv`` until the next frame; with frames
but nothing due it looks again one ``idle_period`` later, so traffic the owner ignores does not
make it wake per frame either.

A bus that cannot be opened, or whose ``recv`` fails (the interface went down, the adapter was
unplugged), is closed and reopened every ``reconnect_period`` seconds; each loss, failed attempt
and reconnection is counted and said once through ``log(level, text)``. ``configure(bus)`` runs
on every bus opened (the bridge's receive filter); an error there is logged, not fatal.

On socketcan the queued frames are taken from the CAN_RAW socket directly (non-blocking, with
python-can's own frame capture) instead of one ``recv(0)`` each, which would ask ``select`` first
for every frame: one system call per frame instead of two. Where the kernel filter could not be
set, python-can's filter is applied to each frame as its ``recv`` would.
"""
from __future__ import annotations

import errno
import threading
import time
from typing import Callable

RECV_TIMEOUT_S = 0.1      # a blocking recv looks at the stop request this often
MAX_BATCH = 1000          # frames handed over at once: a flood is handled in slices, without sleeping


class BusReader:
    def __init__(self, open_bus: Callable[[], object], on_frames: Callable[[list], None],
                 reconnect_period: float = 1.0, log: Callable[[str, str], None] | None = None,
                 on_tick: Callable[[int], float | None] | None = None, idle_period: float = 0.01,
                 configure: Callable[[object], None] | None = None):
        self.open_bus = open_bus
        self.on_frames = on_frames
        self.on_tick = on_tick
        self.idle_period = idle_period
        self.configure = configure
        self.reconnect_period = reconnect_period
        self.log = log or (lambda level, text: None)
        self.bus = None
        self.counters = {'bus_losses': 0, 'open_failures': 0, 'reconnects': 0, 'frame_errors': 0,
                         'tick_errors': 0}
        self.wakeups = 0                      # passes of the loop: what the thread costs beside its frames
        self.last_error = ''
        self.cpu_s = 0.0                      # CPU time of the reader thread so far
        self.opened_once = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def connected(self) -> bool:
        return self.bus is not None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name='can_reader', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close()

    def _close(self) -> None:
        bus, self.bus = self.bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:  # noqa: BLE001 - a bus already gone cannot be shut down cleanly
                pass

    def _open(self) -> bool:
        try:
            bus = self.open_bus()
        except Exception as exc:  # noqa: BLE001 - python-can raises per interface
            self.counters['open_failures'] += 1
            text = ' '.join(str(exc).split())[:200]
            if text != self.last_error:
                self.log('error', f'cannot open the CAN bus: {text}; retrying every {self.reconnect_period:g} s')
            self.last_error = text
            return False
        if self.configure is not None:
            try:
                self.configure(bus)
            except Exception as exc:  # noqa: BLE001 - a filter the interface refuses: read unfiltered
                self.log('warning', f'CAN bus opened without its configuration: {" ".join(str(exc).split())[:200]}')
        self.bus = bus
        if self.opened_once:
            self.counters['reconnects'] += 1
            self.log('info', 'CAN bus reconnected')
        else:
            self.log('info', 'CAN bus open')
        self.opened_once = True
        self.last_error = ''
        self.cpu_s = time.thread_time()
        return True

    def _queued(self, bus):
        """``queued(batch)``: ``batch`` with the frames queued on ``bus`` appended (up to MAX_BATCH)."""
        try:
            from can.interfaces.socketcan import SocketcanBus
            from can.interfaces.socketcan.socketcan import capture_message
        except ImportError:          # python-can without its socketcan module (not Linux)
            SocketcanBus = None
        if SocketcanBus is not None and isinstance(bus, SocketcanBus) and hasattr(bus, 'socket'):
            import can
            sock = bus.socket
            sock.setblocking(False)          # python-can's own recv selects before it reads: unaffected
            software_filter = not bus._is_filtered and bus._filters is not None

            def queued(batch):
                while len(batch) < MAX_BATCH:
                    try:
                        msg = capture_message(sock)
                    except can.CanOperationError as exc:
                        if exc.error_code in (errno.EAGAIN, errno.EWOULDBLOCK):
                            return batch
                        raise
                    if msg is not None and (not software_filter or bus._matches_filters(msg)):
                        batch.append(msg)
                return batch
            return queued

        def queued(batch):
            while len(batch) < MAX_BATCH:
                msg = bus.recv(0.0)
                if msg is None:
                    break
                batch.append(msg)
            return batch
        return queued

    def _tick(self, read_ns: int) -> float | None:
        if self.on_tick is None:
            return None
        try:
            return self.on_tick(read_ns)
        except Exception:  # noqa: BLE001 - a bad sample must not stop the reader
            self.counters['tick_errors'] += 1
            return self.idle_period

    def _run(self) -> None:
        try:
            self._loop()
        finally:
            self.cpu_s = time.thread_time()

    def _loop(self) -> None:
        stop = self._stop
        wait = None
        queued = None
        while not stop.is_set():
            if self.bus is None:
                if not self._open():
                    stop.wait(self.reconnect_period)
                    wait = None
                    continue
                queued = self._queued(self.bus)
            self.wakeups += 1
            try:
                # nothing due: block for the next frame; then the frames queued since the last look
                if wait is None:
                    msg = self.bus.recv(RECV_TIMEOUT_S)
                    read_ns = time.time_ns()
                    batch = queued([msg]) if msg is not None else []
                else:
                    read_ns = time.time_ns()
                    batch = queued([])
            except Exception as exc:  # noqa: BLE001 - the bus went away
                self.counters['bus_losses'] += 1
                self.last_error = ' '.join(str(exc).split())[:200]
                self.log('error', f'CAN bus lost: {self.last_error}; reconnecting every {self.reconnect_period:g} s')
                self._close()
                stop.wait(self.reconnect_period)
                wait = None
                continue
            if batch:
                try:
                    self.on_frames(batch)
                except Exception:  # noqa: BLE001 - a frame is never allowed to stop the reader
                    self.counters['frame_errors'] += 1
            wait = self._tick(read_ns)       # after the frames: the samples hold them
            if wait is None and batch:
                wait = self.idle_period
            self.cpu_s = time.thread_time()
            if len(batch) >= MAX_BATCH:
                wait = 0.0
            elif wait:
                time.sleep(wait)             # cheaper than an Event wait; stop() waits it out
