"""Helpers for topic-level tests: a ROS domain of the test run's own, node processes started the
way the run script starts them (scripts/ros2_run), and waiting on topics.

Nothing here is mocked: nodes are separate processes talking real Fast DDS over shared memory,
discovery limited to this host.
"""
from __future__ import annotations

import atexit
import fcntl
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Callable, Sequence

REPO = Path(__file__).resolve().parents[1]
_domain_lock = None
_started: list["NodeProcess"] = []  # every node process of this test run (stop_all cleans up)


def stop_all() -> None:
    """Stop every node process a test started and left running (a failed or timed-out test):
    no orphaned node may outlive the test run and load the machine or answer the next run."""
    for node in list(_started):
        try:
            node.stop(timeout=3.0)
        except Exception:  # noqa: BLE001 - best effort at teardown
            pass
    _started.clear()


atexit.register(stop_all)


def claim_domain() -> int:
    """Hold an exclusive lock on a free ROS domain id (1..100) for the life of this process.

    The same lock files as scripts/env.sh, so tests never share a domain with a demo or another
    test run on this host.
    """
    global _domain_lock
    if _domain_lock is not None:
        return int(os.environ["ROS_DOMAIN_ID"])
    for domain in range(1, 101):
        handle = open(f"/tmp/owc-ros-domain-{domain}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        _domain_lock = handle
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        return domain
    raise RuntimeError("all ROS domains 1..100 are in use on this host")


def require_ros_env() -> None:
    """Fail with a clear message when the test was not started under scripts/env.sh."""
    missing = [k for k in ("AMENT_PREFIX_PATH", "RMW_IMPLEMENTATION") if not os.environ.get(k)]
    if missing or os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        raise RuntimeError(
            "ROS tests need the project environment: run `make test`, or "
            "`. scripts/env.sh && python -m pytest ...` after scripts/setup.sh"
        )


class NodeProcess:
    """One node in its own process, started with scripts/ros2_run; output goes to a log file."""

    def __init__(self, pkg: str, exe: str, args: Sequence[str] = (), log_dir: Path | None = None,
                 namespace: str | None = None, params: dict | None = None) -> None:
        ros_args = []
        if namespace:
            ros_args += ["-r", f"__ns:={namespace}"]
        for key, value in (params or {}).items():
            ros_args += ["-p", f"{key}:={_param_text(value)}"]
        cmd = [str(REPO / "scripts" / "ros2_run"), pkg, exe, *args]
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        self.cmd = cmd
        log_dir = log_dir or Path(os.environ.get("ROS_LOG_DIR", "/tmp"))
        log_dir.mkdir(parents=True, exist_ok=True)
        name = f"{namespace or ''}_{exe}".strip("/").replace("/", "_")
        self.log_path = log_dir / f"{name}.{os.getpid()}.{int(time.time() * 1000) % 10**6}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        _started.append(self)

    @classmethod
    def script(cls, path: Path, args: Sequence[str] = (), log_dir: Path | None = None) -> "NodeProcess":
        """A node script run with this interpreter (test-only helper nodes)."""
        self = cls.__new__(cls)
        self.cmd = [os.environ.get("OWC_VENV", str(REPO / ".venv")) + "/bin/python", str(path), *args]
        log_dir = log_dir or Path(os.environ.get("ROS_LOG_DIR", "/tmp"))
        self.log_path = log_dir / f"{path.stem}.{os.getpid()}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(self.cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        _started.append(self)
        return self

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_exit(self, timeout: float) -> int:
        return self.proc.wait(timeout=timeout)

    def stop(self, timeout: float = 5.0) -> int:
        """SIGINT (what Ctrl-C sends), then SIGKILL if the node does not go."""
        if self in _started:
            _started.remove(self)
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=timeout)
        else:
            try:  # the leader is gone; children of its group may not be
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self._log.close()
        return self.proc.returncode

    def __enter__(self) -> "NodeProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _param_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_param_text(v) for v in value) + "]"
    if isinstance(value, str):
        return value
    return repr(value)


def spin_until(node, predicate: Callable[[], bool], timeout: float, period: float = 0.02) -> bool:
    """Spin `node` until predicate() holds or timeout (s) passes; returns whether it held."""
    import rclpy

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=period)
        if predicate():
            return True
    return predicate()


def call_idempotent(node, client, request, timeout: float, resend_every: float = 3.0):
    """Call a service whose request may be repeated without changing the outcome (a world reset
    to given positions) and return the first response, or None after `timeout` s.

    Fast DDS waits only 100 ms for the client's response reader to match before it drops a
    response ("failed to send response (timeout): client will not receive response",
    rmw_fastrtps #390 / #467), and wait_for_service can return before that match on a loaded
    machine: one request can then hang for ever. So the request is sent again every
    `resend_every` s until one response arrives."""
    deadline = time.monotonic() + timeout
    futures = []
    while time.monotonic() < deadline:
        futures.append(client.call_async(request))
        slot = min(resend_every, deadline - time.monotonic())
        if spin_until(node, lambda: any(f.done() for f in futures), timeout=slot):
            return next(f for f in futures if f.done()).result()
    return None


def reset_world(node, request, service: str = "/reset_world", wait_s: float = 30.0,
                timeout: float = 20.0, resend_every: float = 3.0) -> None:
    """Reset the sim node's world with one ResetWorld request (idempotent: given positions) and
    assert it was answered and succeeded; the client is destroyed afterwards."""
    from owc_msgs.srv import ResetWorld

    client = node.create_client(ResetWorld, service)
    try:
        assert client.wait_for_service(timeout_sec=wait_s), f"no {service} service in {wait_s} s"
        response = call_idempotent(node, client, request, timeout=timeout,
                                   resend_every=resend_every)
        assert response is not None, f"no {service} response in {timeout} s"
        assert response.success, response.message
    finally:
        node.destroy_client(client)
