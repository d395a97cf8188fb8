"""Sim2Real: recorded run -> (real, sim) pairs through owc_sim.core's camera, the 4-layer CNN
undoes a known camera distortion on held-out scans, the model file and its refusals, the CLI."""
import json

import numpy as np
import pytest
import torch

from owc_hw import sim2real as s2r
from owc_hw import sim2real_data as data

N, EPOCHS = 1200, 25


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    d = tmp_path_factory.mktemp("s2r")
    data.synthetic_run(d / "run.npz", N, seed=3)
    return data.collect(d / "run.npz", d / "pairs.npz"), d


@pytest.fixture(scope="module")
def trained(pairs):
    p, d = pairs
    model, mcfg, ho = s2r.train(p["real"], p["sim"], s2r.TrainConfig(epochs=EPOCHS,
                                                                      holdout=0.2),
                                p["palette"], log=lambda _: None)
    s2r.save_model(d / "model.pt", model, mcfg)
    return model, mcfg, ho, d / "model.pt"


def test_collect_renders_the_recorded_poses(pairs):
    p, d = pairs
    run = data.load_run(d / "run.npz")
    assert p["real"].shape == p["sim"].shape == (N, 64, 3)
    # the sim scan of each recorded pose is the scan the "real" row was made from
    again = np.rint(data.distort(p["sim"], seed=3) * 255) / 255.0
    assert np.abs(again - p["real"]).max() < 1e-6
    # sim scans contain only palette colours and black
    def codes(a):
        return {tuple(c) for c in np.rint(np.asarray(a).reshape(-1, 3) * 255).astype(int)}

    assert codes(p["sim"]) <= codes(np.concatenate([p["palette"], [[0, 0, 0]]]))
    assert run["scans"].dtype == np.uint8 and (p["sim"].sum(-1) > 0).mean() > 0.05


def test_cnn_undoes_the_distortion_on_held_out_scans(pairs, trained):
    p, _ = pairs
    model, mcfg, ho, _ = trained
    res = s2r.evaluate(model, mcfg, p["real"][ho], p["sim"][ho])
    print("held-out", json.dumps(res))
    assert res["n"] == int(0.2 * N)
    assert res["mse_after"] < 0.3 * res["mse_before"], res
    assert res["pixel_exact_after_snap"] > max(0.98, res["pixel_exact_snap_only"]), res


def test_load_sim2real_is_the_line_scan_nodes_callable(pairs, trained):
    p, _ = pairs
    model, mcfg, ho, path = trained
    f = s2r.load_sim2real(path)
    scan = p["real"][ho[0]]
    out = f(scan)
    assert out.shape == (64, 3) and out.dtype == np.float32
    np.testing.assert_array_equal(out, s2r.apply(model, mcfg, scan, snap=True))
    wide = data.resample(scan[None], 320)[0]                 # a camera row wider than W
    assert f(wide).shape == (320, 3)
    raw = s2r.load_sim2real(path, snap=False)(scan)
    assert np.all((raw >= 0) & (raw <= 1))
    assert s2r.load_model is s2r.load_sim2real


def test_model_file_refusals(trained, tmp_path):
    *_, path = trained
    blob = torch.load(str(path), weights_only=True)
    torch.save({**blob, "format_version": 99}, str(tmp_path / "v99.pt"))
    with pytest.raises(s2r.Sim2RealFormatError, match="version 99, this code reads 1"):
        s2r.load_sim2real(tmp_path / "v99.pt")
    torch.save({"state_dict": blob["state_dict"]}, str(tmp_path / "noformat.pt"))
    with pytest.raises(s2r.Sim2RealFormatError, match="expected 'owc-sim2real'"):
        s2r.load_sim2real(tmp_path / "noformat.pt")
    cfg = json.loads(blob["config_json"])
    torch.save({**blob, "config_json": json.dumps({**cfg, "channels": 8})},
               str(tmp_path / "mismatch.pt"))
    with pytest.raises(s2r.Sim2RealFormatError, match="do not match"):
        s2r.load_sim2real(tmp_path / "mismatch.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(s2r.Sim2RealFormatError, match="not a Sim2Real model"):
        s2r.load_sim2real(tmp_path / "junk.pt")
    with pytest.raises(s2r.Sim2RealFormatError, match="no such"):
        s2r.load_sim2real(tmp_path / "absent.pt")


def test_run_format_refusals(tmp_path):
    np.savez(tmp_path / "other.npz", format="something", version=1)
    with pytest.raises(data.DataFormatError, match="expected 'owc-run'"):
        data.load_run(tmp_path / "other.npz")
    np.savez(tmp_path / "v2.npz", format="owc-run", version=2)
    with pytest.raises(data.DataFormatError, match="version 2"):
        data.load_run(tmp_path / "v2.npz")


def test_cli_collect_train_eval(tmp_path, capsys):
    run, pairs, model = (str(tmp_path / n) for n in ("run.npz", "pairs.npz", "m.pt"))
    assert s2r.main(["synth", "--out", run, "--n", "200"]) == 0
    assert s2r.main(["collect", "--run", run, "--out", pairs]) == 0
    assert s2r.main(["train", "--pairs", pairs, "--out", model, "--epochs", "2"]) == 0
    capsys.readouterr()
    assert s2r.main(["eval", "--model", model, "--pairs", pairs]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["n"] == 200 and res["mse_after"] >= 0
    assert s2r.main(["eval", "--model", pairs, "--pairs", pairs]) == 2      # not a model
    assert "not a Sim2Real model" in capsys.readouterr().err
