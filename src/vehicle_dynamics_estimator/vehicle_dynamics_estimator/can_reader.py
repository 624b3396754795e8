"""A python-can bus read in a thread of its own, with a fixed-rate tick, reopened when it goes
away (no ROS).

Received frames go to ``on_frames(list of msgs)`` in batches: every ``batch_period`` seconds the
reader takes what is queued and hands it over, so it wakes a fixed few hundred times a second
instead of once per frame (0: it blocks for each frame). ``on_tick()`` is called every
``tick_period`` seconds from the same thread (the bridge samples and publishes there): waiting
for frames never runs past the next tick, and one thread waking a few hundred times a second
costs a fraction of a ROS timer at 100 Hz beside a reader thread at 2000 frames/s. A tick that
falls behind by more than a period is dropped, not caught up.

A bus that cannot be opened, or whose ``recv`` fails (the interface went down, the adapter was
unplugged), is closed and reopened every ``reconnect_period`` seconds; each loss, failed attempt
and reconnection is counted and said once through ``log(level, text)``.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

RECV_TIMEOUT_S = 0.1
MAX_BATCH = 1000


class BusReader:
    def __init__(self, open_bus: Callable[[], object], on_frames: Callable[[list], None],
                 reconnect_period: float = 1.0, log: Callable[[str, str], None] | None = None,
                 batch_period: float = 0.0, on_tick: Callable[[], None] | None = None,
                 tick_period: float = 0.01):
        self.open_bus = open_bus
        self.on_frames = on_frames
        self.on_tick = on_tick
        self.tick_period = tick_period
        self.reconnect_period = reconnect_period
        self.batch_period = batch_period
        self.log = log or (lambda level, text: None)
        self.bus = None
        self.counters = {'bus_losses': 0, 'open_failures': 0, 'reconnects': 0, 'frame_errors': 0,
                         'tick_errors': 0, 'ticks_dropped': 0}
        self.last_error = ''
        self.cpu_s = 0.0                      # CPU time of the reader thread so far
        self.opened_once = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._next_tick = 0.0

    @property
    def connected(self) -> bool:
        return self.bus is not None

    def start(self) -> None:
        self._next_tick = time.monotonic() + self.tick_period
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
            self.bus = self.open_bus()
        except Exception as exc:  # noqa: BLE001 - python-can raises per interface
            self.counters['open_failures'] += 1
            text = ' '.join(str(exc).split())[:200]
            if text != self.last_error:
                self.log('error', f'cannot open the CAN bus: {text}; retrying every {self.reconnect_period:g} s')
            self.last_error = text
            return False
        if self.opened_once:
            self.counters['reconnects'] += 1
            self.log('info', 'CAN bus reconnected')
        else:
            self.log('info', 'CAN bus open')
        self.opened_once = True
        self.last_error = ''
        self.cpu_s = time.thread_time()
        return True

    def _tick(self) -> float:
        """Run the tick if due; seconds until the next one."""
        now = time.monotonic()
        if self.on_tick is None:
            return RECV_TIMEOUT_S
        if now >= self._next_tick:
            try:
                self.on_tick()
            except Exception:  # noqa: BLE001 - a bad sample must not stop the reader
                self.counters['tick_errors'] += 1
            self._next_tick += self.tick_period
            if self._next_tick < now:
                self.counters['ticks_dropped'] += int((now - self._next_tick) / self.tick_period) + 1
                self._next_tick = now + self.tick_period
        return max(0.0, self._next_tick - time.monotonic())

    def _pause(self, seconds: float) -> None:
        """Wait without a bus: nothing arrives, so the ticks meanwhile are skipped, not dropped."""
        self._stop.wait(seconds)
        self._next_tick = time.monotonic()

    def _run(self) -> None:
        try:
            self._loop()
        finally:
            self.cpu_s = time.thread_time()

    def _loop(self) -> None:
        stop = self._stop
        until_tick = 0.0
        while not stop.is_set():
            if self.bus is None and not self._open():
                self._pause(self.reconnect_period)
                continue
            # with a batch period: poll, take what is queued, sleep (one wake-up per period, never
            # per frame); without: block until a frame (or the next tick)
            first_wait = 0.0 if self.batch_period > 0 else min(until_tick, RECV_TIMEOUT_S)
            try:
                msg = self.bus.recv(first_wait)
                batch = []
                while msg is not None:
                    batch.append(msg)
                    if len(batch) >= MAX_BATCH:
                        break
                    msg = self.bus.recv(0.0)
            except Exception as exc:  # noqa: BLE001 - the bus went away
                self.counters['bus_losses'] += 1
                self.last_error = ' '.join(str(exc).split())[:200]
                self.log('error', f'CAN bus lost: {self.last_error}; reconnecting every {self.reconnect_period:g} s')
                self._close()
                self._pause(self.reconnect_period)
                continue
            if batch:
                try:
                    self.on_frames(batch)
                except Exception:  # noqa: BLE001 - a frame is never allowed to stop the reader
                    self.counters['frame_errors'] += 1
            until_tick = self._tick()          # after the frames: the sample holds them
            self.cpu_s = time.thread_time()
            if self.batch_period > 0 and len(batch) < MAX_BATCH:
                pause = self.batch_period
                if self.on_tick is not None:
                    pause = min(pause, self._next_tick - time.monotonic())
                if pause > 0:
                    time.sleep(pause)          # cheaper than an Event wait; stop() waits it out
