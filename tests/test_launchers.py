"""One launcher truth: scripts/run_graph.sh and docker/robot.sh take their nodes and parameters
from `owc_graph` of scripts/node_params.sh (the launch description owc_bringup.graph and its
config/*.yaml, which launch/*.launch.py read too: tests/test_launch_descriptions.py), and what
they pass is accepted by the nodes' and SerialLink's own checks.

robot.sh once started the serial transceiver without slot_ms: it got the sim link's 25 ms, which
SerialLink refuses (< 88 ms), so the rig container would have restarted in a loop; the tests
here read the command lines both launchers really build (their dry runs), so such a drift fails.
Also: `run_graph.sh --episodes 0` runs until stopped and exits cleanly on Ctrl-C.
"""
from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import time
from dataclasses import fields
from pathlib import Path
from typing import Dict, List

import pytest

from owc_hw.phy import SerialLink, check_slot_ms, firmware_frame_ms
from owc_hw.transceiver_core import TransceiverParams
from owc_policy.agent import PolicyParams
from owc_common.node_params import ParamError

REPO = Path(__file__).resolve().parents[1]
LAUNCHERS = ("scripts/run_graph.sh", "docker/robot.sh")
# set only by the launch description (owc_bringup.graph + config/*.yaml): a launcher passing
# one of these itself bypasses it
SHARED = ("link:=", "slot_ms:=", "n_slots:=", "serial_port:=", "frame_max_age_s:=",
          "checkpoint:=")


def parse_dry_run(stdout: str) -> Dict[str, List[str]]:
    """'NAME: argv...' lines -> {NAME: argv}."""
    out = {}
    for line in stdout.splitlines():
        name, _, rest = line.partition(": ")
        out[name] = shlex.split(rest)
    return out


def ros_params(argv: List[str]) -> Dict[str, str]:
    return {a.split(":=", 1)[0]: a.split(":=", 1)[1]
            for flag, a in zip(argv, argv[1:]) if flag == "-p"}


def typed(cls, params: Dict[str, str]):
    """The node's parameter dataclass built from command-line strings (type of each default)."""
    kinds = {f.name: type(f.default) for f in fields(cls)}
    return cls(**{k: kinds[k](v) for k, v in params.items() if k in kinds})


def robot_sh(robot_id: int, n_robots: int, checkpoint: str) -> Dict[str, List[str]]:
    env = {**os.environ, "OWC_HOME": str(REPO), "OWC_DRY_RUN": "1", "ROBOT_ID": str(robot_id),
           "N_ROBOTS": str(n_robots), "CHECKPOINT": checkpoint, "SERIAL_PORT": "/dev/ttyUSB7"}
    out = subprocess.run(["bash", str(REPO / "docker/robot.sh")], env=env, capture_output=True,
                         text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    return parse_dry_run(out.stdout)


def run_graph(*args: str) -> Dict[str, List[str]]:
    out = subprocess.run(["bash", str(REPO / "scripts/run_graph.sh"), "--dry-run", *args],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    return parse_dry_run(out.stdout)


@pytest.fixture
def checkpoint(tmp_path) -> str:
    (tmp_path / "ckpt").mkdir()
    (tmp_path / "ckpt/checkpoint.pt").write_bytes(b"")   # PolicyParams checks it exists
    return str(tmp_path / "ckpt")


def test_both_launchers_take_node_parameters_from_the_one_file():
    for path in LAUNCHERS:
        code = [ln for ln in (REPO / path).read_text().splitlines()
                if not ln.lstrip().startswith("#")]
        assert any(re.search(r'^\s*\. "\$\w+/scripts/node_params\.sh"', ln) for ln in code), path
        assert any(re.search(r"\bowc_graph (sim_twin|rig)\b", ln) for ln in code), path
        for key in SHARED:
            assert not [ln for ln in code if key in ln], f"{path} sets {key} itself"
    assert "COPY scripts scripts" in (REPO / "docker/Dockerfile").read_text()  # in the image


@pytest.mark.parametrize("n_robots", [2, 3, 4])
def test_rig_transceiver_parameters_pass_serial_links_own_check(n_robots, checkpoint):
    nodes = robot_sh(1, n_robots, checkpoint)
    p = typed(TransceiverParams, ros_params(nodes["transceiver"]))   # the node's own check
    assert (p.link, p.mode, p.n_slots) == ("serial", "realtime", n_robots)
    assert check_slot_ms(p.slot_ms, p.n_slots) >= firmware_frame_ms()
    link = SerialLink("loop://", 1, p.n_slots, p.slot_ms, align=False)  # what the node builds
    link.close()
    policy = typed(PolicyParams, ros_params(nodes["policy"]))
    # each robot sends once a TDMA cycle: the policy must keep frames at least that long
    assert policy.mode == "realtime" and policy.frame_max_age_s > n_robots * p.slot_ms / 1000.0


def test_the_default_slot_robot_sh_used_to_get_is_refused():
    # why the missing slot_ms mattered: the node's default is for the 8 kbit/s sim link
    with pytest.raises(ParamError, match="'slot_ms' = 25.0 is invalid for link serial"):
        check_slot_ms(TransceiverParams().slot_ms, 3)


def test_run_graph_and_robot_sh_start_a_robot_alike(checkpoint):
    rig = robot_sh(1, 3, checkpoint)
    for args in (("--mode", "hw"), ("--link", "serial")):
        graph = run_graph("--checkpoint", checkpoint, "--robots", "3", *args)
        for node in ("transceiver", "policy"):
            want = ros_params(rig[node])
            got = ros_params(graph[f"{node}1"])
            want.pop("serial_port", None), got.pop("serial_port", None)   # the site's device
            assert got == want, (args, node)
            assert rig[node][:3] == ["ros2", "run", graph[f"{node}1"][0]]  # same package, exe
            assert rig[node][3] == graph[f"{node}1"][1]
    hw = run_graph("--checkpoint", checkpoint, "--mode", "hw", "--no-record")
    assert {n.rstrip("0123456789") for n in hw} == set(rig)                # the same nodes


def test_run_graph_refuses_bad_counts_and_lockstep_on_serial(checkpoint):
    for args, msg in ((("--episodes", "-1"), "--episodes must be a whole number >= 0"),
                      (("--robots", "0"), "--robots must be a whole number >= 1"),
                      (("--mode", "hw", "--sync", "lockstep"), "need --sync realtime")):
        out = subprocess.run(["bash", str(REPO / "scripts/run_graph.sh"), "--dry-run",
                              "--checkpoint", checkpoint, *args], capture_output=True, text=True)
        assert out.returncode == 2 and msg in out.stderr, (args, out.stderr)
    sim = run_graph("--checkpoint", checkpoint, "--episodes", "0")["sim"]
    params = ros_params(sim)
    assert params["episodes"] == "0" and "block" not in params   # 0 = never stop, default block
    sim = run_graph("--checkpoint", checkpoint, "--episodes", "7")["sim"]
    assert ros_params(sim)["block"] == "7"


def _processes_mentioning(text: str) -> List[int]:
    """Pids whose command line contains `text` (read from /proc; nothing is signalled)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                if text in (d / "cmdline").read_bytes().decode(errors="replace"):
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


@pytest.mark.ros
def test_episodes_0_runs_until_stopped_then_exits_cleanly(ros_context, tmp_path):
    from graph_helpers import make_checkpoint

    ckpt = make_checkpoint(tmp_path / "small")
    out = tmp_path / "run"
    log = open(tmp_path / "run_graph.log", "w")
    # its own session (the nodes' groups are its children's); SIGINT at its default, as from a
    # terminal, even when this test runner was started with SIGINT ignored
    proc = subprocess.Popen(
        ["bash", str(REPO / "scripts/run_graph.sh"), "--checkpoint", str(ckpt), "--episodes", "0",
         "--no-record", "--out", str(out)], stdout=log, stderr=subprocess.STDOUT,
        start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    summary = Path(f"{out}.jsonl")
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if summary.exists() and summary.read_text().count("\n") >= 1:
                break
            time.sleep(0.5)
        assert proc.poll() is None, (tmp_path / "run_graph.log").read_text()
        assert summary.exists(), "no episode finished in 240 s"
        time.sleep(3.0)                 # a finished episode is no reason to stop: it goes on
        assert proc.poll() is None, (tmp_path / "run_graph.log").read_text()
        os.kill(proc.pid, signal.SIGINT)
        rc = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
        log.close()
    text = (tmp_path / "run_graph.log").read_text()
    assert rc == 0, text
    assert "episodes 0: until stopped" in text and "[run_graph] stopping" in text, text
    assert "| comm |" in text, text     # the arrival table of the episodes that ran
    deadline = time.monotonic() + 5
    while _processes_mentioning(str(tmp_path)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _processes_mentioning(str(tmp_path)) == [], "nodes outlived run_graph.sh"
