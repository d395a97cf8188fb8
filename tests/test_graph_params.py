"""A bad parameter stops each node of the graph at start with a clear message (exit 2)."""
import pytest

from ros_helpers import NodeProcess

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("pkg, exe, params, name", [
    ("owc_sim", "sim_node", {"mode": "turbo"}, "mode"),
    ("owc_hw", "linescan_node", {"fov_deg": -5.0}, "fov_deg"),
    ("owc_hw", "transceiver_node", {"link": "radio"}, "link"),
    ("owc_policy", "policy_node", {"checkpoint": "/nonexistent"}, "checkpoint"),
    ("owc_sim", "sim_node", {"summary_path": "/proc/no/such/dir/summary.jsonl"},
     "summary_path"),
])
def test_bad_parameter_stops_node_with_a_clear_message(ros_context, tmp_path, pkg, exe, params,
                                                       name):
    proc = NodeProcess(pkg, exe, log_dir=tmp_path, namespace="/robot0", params=params)
    try:
        rc = proc.wait_exit(timeout=30.0)
        out = proc.output()
    finally:
        proc.stop()
    assert rc == 2, out
    assert f"parameter '{name}'" in out and "allowed" in out, out
