"""The set-up path and the environment every run uses: clear errors on a wrong machine, an
idempotent second run, and no DDS packet leaving the host."""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SETUP = REPO / "scripts" / "setup.sh"


def _run_setup(env_extra: dict, path: str | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("OWC_")}
    env.update(env_extra)
    if path is not None:
        env["PATH"] = path
    return subprocess.run(["/bin/bash", str(SETUP)], env=env, capture_output=True, text=True,
                          timeout=timeout)


def _bin_dir(tmp_path: Path, tools: list[str]) -> str:
    """A PATH holding only the named tools (plus what bash needs to start the script)."""
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for tool in tools + ["dirname", "bash"]:
        found = shutil.which(tool)
        if found:
            (bindir / tool).symlink_to(found)
    return str(bindir)


def test_wrong_python_version_is_named(tmp_path):
    fake = tmp_path / "python3.10"
    fake.write_text("#!/bin/sh\necho 3.10\n")
    fake.chmod(0o755)
    result = _run_setup({"OWC_PYTHON": str(fake)})
    assert result.returncode != 0
    assert "Python 3.10" in result.stderr and "need exactly 3.11" in result.stderr
    assert "Traceback" not in result.stderr


def test_missing_python_says_what_to_install():
    result = _run_setup({"OWC_PYTHON": "python3.11-not-here"})
    assert result.returncode != 0
    assert "apt-get install python3.11" in result.stderr


def test_missing_cmake_says_what_to_install(tmp_path):
    path = _bin_dir(tmp_path, [shutil.which("python3.11") and "python3.11", "g++"])
    result = _run_setup({}, path=path)
    assert result.returncode != 0
    assert "no cmake" in result.stderr and "apt-get install cmake" in result.stderr


def test_missing_compiler_says_what_to_install(tmp_path):
    path = _bin_dir(tmp_path, ["python3.11", "cmake"])
    result = _run_setup({}, path=path)
    assert result.returncode != 0
    assert "no C++ compiler" in result.stderr and "apt-get install g++" in result.stderr


def test_failing_workspace_points_at_the_log(tmp_path):
    ws = tmp_path / "ws"
    shutil.copytree(REPO / "ros2_ws" / "src" / "owc_msgs", ws / "src" / "owc_msgs")
    (ws / "src" / "owc_msgs" / "msg" / "Beacon.msg").write_text("not_a_type field  # broken\n")
    result = _run_setup({"OWC_WS": str(ws), "OWC_SKIP_APT": "1"})
    assert result.returncode != 0
    assert "colcon build of ros2_ws failed" in result.stderr
    assert f"{ws}/log/latest_build/owc_msgs/stdout_stderr.log" in result.stderr
    assert (ws / "log" / "latest_build" / "owc_msgs" / "stdout_stderr.log").exists()


def test_second_setup_run_does_no_work():
    first = _run_setup({"OWC_SKIP_APT": "1"})
    assert first.returncode == 0, first.stdout + first.stderr
    second = _run_setup({"OWC_SKIP_APT": "1"})
    assert second.returncode == 0, second.stdout + second.stderr
    assert "venv: up to date with requirements.lock" in second.stdout
    assert "colcon: ros2_ws up to date" in second.stdout
    assert "numba: kernel cache up to date" in second.stdout
    assert "installing" not in second.stdout and "building" not in second.stdout


# what a sim node does first (owc_sim.sim_node: TwinLoop.from_params, start, a step), run the
# way the node runs it (the colcon install on PYTHONPATH), reporting numba's compile counters
_SIM_START = """
import json
from owc_sim.core import kernels
from owc_sim.sim_params import SimParams
from owc_sim.twin_loop import TwinLoop
loop = TwinLoop.from_params(SimParams(n_agents=3))
loop.start()
loop.twin.step()
print(json.dumps({k: [sum(getattr(kernels, k).stats.cache_hits.values()),
                      sum(getattr(kernels, k).stats.cache_misses.values())]
                  for k in ("reset_kernel", "step_kernel")}))
"""


def test_setup_leaves_the_sim_nodes_kernels_compiled():
    """A fresh clone's first sim node compiled numba's kernels for 18.6 s before its first
    tick, past what its peers waited (CI: test_graph_bad_input). setup.sh now fills the cache
    (owc_sim.core.jit_warm): the node's start loads every kernel, compiles none."""
    import json
    out = subprocess.run(["/bin/bash", "-c", f". scripts/env.sh && python -c '{_SIM_START}'"],
                         cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    counts = json.loads(out.stdout.strip().splitlines()[-1])
    for kernel, (hits, misses) in counts.items():
        assert misses == 0 and hits >= 1, (kernel, hits, misses)


def test_env_script_keeps_dds_on_this_host():
    out = subprocess.run(["/bin/bash", "-c", ". scripts/env.sh && env"], cwd=REPO,
                         capture_output=True, text=True, check=True,
                         env={"PATH": os.environ["PATH"], "HOME": os.environ.get("HOME", "/root")}).stdout
    env = dict(line.split("=", 1) for line in out.splitlines() if "=" in line)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert 1 <= int(env["ROS_DOMAIN_ID"]) <= 100
    assert env["ROS_LOG_DIR"].startswith(str(REPO))


@pytest.mark.ros
@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("unshare") or not shutil.which("ip"),
                    reason="needs root, unshare and ip to make a network namespace")
def test_no_dds_packet_leaves_the_host():
    """Two nodes exchange messages inside a network namespace whose only non-loopback interface
    is a veth; its transmit counter must stay at zero. A SUBNET run is the control that shows
    the probe does see discovery traffic when it happens."""
    probe = str(REPO / "tests" / "nodes" / "netns_probe.sh")

    def offhost(range_: str) -> int:
        out = subprocess.run(["unshare", "-n", probe, range_], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 0, out.stdout + out.stderr
        lines = dict(line.split(" ", 1) for line in out.stdout.splitlines() if " " in line)
        assert int(lines["echoed"]) > 0, out.stdout
        return int(lines["offhost_tx_packets"])

    assert offhost("LOCALHOST") == 0
    assert offhost("SUBNET") > 0
