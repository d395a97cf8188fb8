"""Test-wide set-up: the pure core is imported straight from the source tree.

Node processes started by integration tests run from the colcon install instead (see
scripts/env.sh); `make test` rebuilds it first, so both are the same code.
"""
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/ros_helpers.py

REPO = Path(__file__).resolve().parents[1]
for pkg in ("owc_common", "owc_sim", "owc_policy", "owc_hw", "owc_bringup"):
    path = str(REPO / "ros2_ws" / "src" / pkg)
    # First on the path even when the venv's owc_src.pth already lists it (at the end, behind
    # the colcon install that scripts/env.sh puts on PYTHONPATH): tests see the source tree.
    while path in sys.path:
        sys.path.remove(path)
    sys.path.insert(0, path)

# Keep unit tests to one thread: the CI machine has two cores and tests run beside other work.
os.environ.setdefault("OMP_NUM_THREADS", "1")
try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover - torch is in the lock file
    pass


@pytest.fixture
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def ros_context():
    """rclpy initialised in this test process, on a ROS domain of this test run's own."""
    from ros_helpers import claim_domain, require_ros_env

    require_ros_env()
    claim_domain()
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


@pytest.fixture
def ros_node(ros_context, request):
    """A fresh test-side node per test, destroyed afterwards."""
    node = ros_context.create_node("test_" + request.node.name.replace("[", "_").replace("]", "")[:40])
    yield node
    node.destroy_node()


@pytest.fixture(autouse=True, scope="session")
def _no_orphan_nodes():
    """At the end of the run, stop any node process a test started and did not stop (a failed
    or timed-out test); module-scoped graphs stay up for all of their module's tests."""
    yield
    import ros_helpers

    ros_helpers.stop_all()
