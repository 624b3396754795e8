"""Shared fixtures of the launch-free test suites.

Every test runs with DDS discovery limited to this machine and a test-specific domain id
(tools/test.sh sets them; they are enforced here too so a bare `pytest` is just as contained).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '73')
os.environ.pop('ROS_STATIC_PEERS', None)


def run_exe(package: str, executable: str, *args, timeout: float = 300, check: bool = False,
            env: dict | None = None) -> subprocess.CompletedProcess:
    """Run an installed executable through ./run (what `ros2 run` runs) and capture its output."""
    proc = subprocess.run([str(ROOT / 'run'), package, executable, *map(str, args)],
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})}, stdin=subprocess.DEVNULL)
    if check and proc.returncode != 0:
        raise AssertionError(f'{package} {executable} failed ({proc.returncode}):\n{proc.stderr}')
    return proc


def start_exe(package: str, executable: str, *args, env: dict | None = None) -> subprocess.Popen:
    """Start an installed executable as a separate process (multi-process tests)."""
    return subprocess.Popen([str(ROOT / 'run'), package, executable, *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {})}, stdin=subprocess.DEVNULL,
                            start_new_session=True)


def stop_process(proc: subprocess.Popen, timeout: float = 10.0) -> tuple[str, str]:
    import signal
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            return proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.communicate()


@pytest.fixture
def ros_context():
    """A private rclpy Context; yields (context, executor); nodes added by the test."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        yield context, executor
    finally:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def spin_until(executor, predicate, timeout: float = 10.0) -> bool:
    """spin_once until predicate() is true or timeout passes; returns predicate()."""
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


@pytest.fixture
def python_exe():
    return sys.executable
