"""Bad files and bad invocations (issue 10): a checkpoint or Sim2Real model that is garbage,
truncated, damaged or holds code is refused with one line naming the file, never loaded; every
CLI's --help works; user errors exit 2 without a traceback."""
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from owc_hw import sim2real as s2r
from owc_policy.learning import checkpoint as ckpt
from owc_common.safe_torch import TorchFileError, load_data

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "ros2_ws/src/owc_policy/checkpoints/simple_spread_maddpg_owc_vc"


class _RunsCode:  # unpickling this calls open(marker, "w"): what weights_only must refuse
    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _bad_files(tmp: Path, good: Path) -> dict:
    blob = good.read_bytes()
    out = {"garbage": tmp / "garbage.pt", "truncated": tmp / "truncated.pt",
           "damaged": tmp / "damaged.pt", "code": tmp / "code.pt", "empty": tmp / "empty.pt"}
    out["garbage"].write_bytes(b"garbage\n" * 10)
    out["truncated"].write_bytes(blob[: len(blob) // 2])
    flipped = bytearray(blob)
    for i in range(len(blob) // 2, len(blob) // 2 + 64):  # inside the tensor data
        flipped[i] ^= 0xFF
    out["damaged"].write_bytes(bytes(flipped))
    torch.save({"format_version": ckpt.FORMAT_VERSION, "x": _RunsCode(tmp / "ran")},
               out["code"])
    out["empty"].write_bytes(b"")
    return out


def test_load_data_refuses_each_kind_of_bad_file(tmp_path):
    files = _bad_files(tmp_path, SHIPPED / ckpt.FILE)
    reasons = {"garbage": "not a zip", "truncated": "not a zip", "empty": "not a zip",
               "damaged": "CRC mismatch", "code": "could run code"}
    for kind, f in files.items():
        with pytest.raises(TorchFileError, match=reasons[kind]) as e:
            load_data(f, "model")
        assert str(f) in str(e.value)
    assert not (tmp_path / "ran").exists()  # the pickled call never ran
    with pytest.raises(TorchFileError, match="no such model"):
        load_data(tmp_path / "missing.pt", "model")
    assert isinstance(load_data(SHIPPED / ckpt.FILE), dict)


def test_checkpoint_and_sim2real_loaders_refuse_bad_files(tmp_path):
    files = _bad_files(tmp_path, SHIPPED / ckpt.FILE)
    for f in files.values():
        with pytest.raises(ckpt.CheckpointError, match=str(f)):
            ckpt.load(f)
        with pytest.raises(s2r.Sim2RealFormatError, match=str(f)):
            s2r.load_net(f)
    with pytest.raises(ckpt.CheckpointError, match="no checkpoint given"):
        ckpt.read("")
    ckpt.load(SHIPPED)  # the shipped checkpoint loads with weights_only


def _cli(*args, cwd=None):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                          timeout=120, cwd=cwd, env=env)


HELP = [("owc_policy.learning.train",), ("owc_policy.learning.evaluate",),
        ("owc_policy.learning.export",), ("owc_policy.learning.checkpoint",),
        ("owc_sim.core.render",), ("owc_hw.sim2real",)]


@pytest.mark.parametrize("module", HELP, ids=lambda m: m[0])
def test_every_cli_help_works(module):
    out = _cli(*module, "--help")
    assert out.returncode == 0, out.stderr
    assert "usage:" in out.stdout and "Traceback" not in out.stderr


def _one_line_error(out, *needles):
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert "Traceback" not in out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert "error:" in last
    for n in needles:
        assert n in last, (n, last)


def test_cli_user_errors_are_one_line_exit_2(tmp_path):
    bad = tmp_path / "garbage.pt"
    bad.write_bytes(b"not a checkpoint")
    _one_line_error(_cli("owc_policy.learning.evaluate", "--checkpoint", str(bad)), str(bad))
    _one_line_error(_cli("owc_policy.learning.evaluate"), "--checkpoint is required")
    _one_line_error(_cli("owc_policy.learning.evaluate", "--checkpoint", str(SHIPPED),
                         "--episodes", "0"), "--episodes")
    _one_line_error(_cli("owc_policy.learning.evaluate", "--checkpoint", str(SHIPPED),
                         "--out", str(tmp_path / "no" / "dir" / "x.json")), "x.json")
    _one_line_error(_cli("owc_policy.learning.export", "export", str(bad),
                         str(tmp_path / "o")), str(bad))
    _one_line_error(_cli("owc_sim.core.render", "--steps", "0", "--out",
                         str(tmp_path / "a.gif")), "--steps")
    _one_line_error(_cli("owc_hw.sim2real", "eval", "--model", str(bad), "--pairs",
                         str(tmp_path / "p.npz")), str(bad))


@pytest.mark.ros
@pytest.mark.parametrize("pkg, exe, param", [("owc_policy", "policy_node", "checkpoint"),
                                              ("owc_hw", "linescan_node", "sim2real_model")])
def test_node_refuses_a_bad_model_file_at_start(ros_context, tmp_path, pkg, exe, param):
    from ros_helpers import NodeProcess
    bad = _bad_files(tmp_path, SHIPPED / ckpt.FILE)
    for kind in ("garbage", "damaged"):
        proc = NodeProcess(pkg, exe, log_dir=tmp_path, namespace="/robot0",
                           params={param: str(bad[kind])})
        try:
            rc = proc.wait_exit(timeout=60.0)
            out = proc.output()
        finally:
            proc.stop()
        assert rc == 2, (kind, out)
        assert f"parameter '{param}'" in out and str(bad[kind]) in out, out
        assert "Traceback" not in out, out
