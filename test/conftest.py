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
# Under pytest-xdist (tools/test.sh runs two workers) each worker gets a domain of its own, the
# next ids after the suite's: two suites' graphs on one domain would hear each other.
if os.environ.get('PYTEST_XDIST_WORKER', '').startswith('gw'):
    os.environ['ROS_DOMAIN_ID'] = str(int(os.environ['ROS_DOMAIN_ID']) + 1
                                      + int(os.environ['PYTEST_XDIST_WORKER'][2:]))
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


def start_exe(package: str, executable: str, *args, env: dict | None = None,
              pipe: bool = True) -> subprocess.Popen:
    """Start an installed executable as a separate process (multi-process tests).

    ``pipe=False`` sends its output to a temporary file (``proc.log_path``) instead of pipes, for
    long-running nodes whose output nobody reads (a full pipe would block them).
    """
    if pipe:
        out = err = subprocess.PIPE
        log_path = None
    else:
        import tempfile
        handle = tempfile.NamedTemporaryFile('w', prefix=f'{executable}_', suffix='.log', delete=False)
        out, err, log_path = handle, subprocess.STDOUT, handle.name
    proc = subprocess.Popen([str(ROOT / 'run'), package, executable, *map(str, args)],
                            stdout=out, stderr=err, text=True,
                            env={**os.environ, **(env or {})}, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    proc.log_path = log_path
    return proc


def wait_for_line(stream, text: str, timeout: float = 30.0) -> str:
    """Read lines of a child's pipe until one contains ``text``; AssertionError on timeout/EOF."""
    import select
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        ready, _, _ = select.select([stream], [], [], max(0.0, deadline - time.monotonic()))
        if not ready:
            break
        line = stream.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            return line
    raise AssertionError(f'no line with {text!r} within {timeout} s; got: {"".join(seen)[-2000:]}')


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
    yield from private_context()


def private_context(domain_id: int | None = None):
    """Generator behind ``ros_context``: a private Context (on ``domain_id`` if given) and executor."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    context = rclpy.Context()
    if domain_id is None:
        rclpy.init(context=context)
    else:
        rclpy.init(context=context, domain_id=domain_id)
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
