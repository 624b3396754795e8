"""A python-can bus read in a thread of its own, reopened when it goes away (no ROS).

Each received frame goes to ``on_frame(msg)``. A bus that cannot be opened, or whose ``recv``
fails (the interface went down, the adapter was unplugged), is closed and reopened every
``reconnect_period`` seconds; each loss, failed attempt and reconnection is counted and said once
through ``log(level, text)``.
"""
from __future__ import annotations

import threading
from typing import Callable

RECV_TIMEOUT_S = 0.1


class BusReader:
    def __init__(self, open_bus: Callable[[], object], on_frame: Callable[[object], None],
                 reconnect_period: float = 1.0, log: Callable[[str, str], None] | None = None):
        self.open_bus = open_bus
        self.on_frame = on_frame
        self.reconnect_period = reconnect_period
        self.log = log or (lambda level, text: None)
        self.bus = None
        self.counters = {'bus_losses': 0, 'open_failures': 0, 'reconnects': 0, 'frame_errors': 0}
        self.last_error = ''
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
        return True

    def _run(self) -> None:
        stop = self._stop
        while not stop.is_set():
            if self.bus is None and not self._open():
                stop.wait(self.reconnect_period)
                continue
            try:
                msg = self.bus.recv(RECV_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 - the bus went away
                self.counters['bus_losses'] += 1
                self.last_error = ' '.join(str(exc).split())[:200]
                self.log('error', f'CAN bus lost: {self.last_error}; reconnecting every {self.reconnect_period:g} s')
                self._close()
                stop.wait(self.reconnect_period)
                continue
            if msg is None:
                continue
            try:
                self.on_frame(msg)
            except Exception:  # noqa: BLE001 - a frame is never allowed to stop the reader
                self.counters['frame_errors'] += 1

