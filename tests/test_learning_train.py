"""owc_policy.learning: few-hundred-step smoke training of every algorithm on the real env,
seeded reproducibility, resume, evaluate, and the CLI entry points."""
import json
from pathlib import Path

import pytest
import torch

from owc_policy.learning import checkpoint as ckpt
from owc_policy.learning.config import TrainConfig
from owc_policy.learning.evaluate import evaluate
from owc_policy.learning.evaluate import main as eval_main
from owc_policy.learning.train import main as train_main
from owc_policy.learning.train import ResumeError, train

TINY = dict(mlp_hidden=32, fg_hidden=32, lstm_hidden=32, conv_filters=8, num_envs=8,
            steps=320, learning_starts=80, batch_size=32, fg_batch_size=32, ppo_minibatch=64,
            ppo_epochs=1, log_every=80, save_every=160, progress=False, buffer_size=2000)


def tiny(tmp_path, **kw):
    return TrainConfig(runs_dir=str(tmp_path), **{**TINY, **kw})


@pytest.mark.parametrize("algo", ["maddpg", "ddpg", "rmaddpg", "marl_trans"])
def test_smoke_training_every_algorithm(tmp_path, algo):
    cfg = tiny(tmp_path, algo=algo)
    out = train(cfg, final_eval_episodes=16)
    assert out["env_steps"] == 320 and out["updates"] > 0
    assert 0.0 <= out["eval"]["success_rate"] <= 100.0
    rows = (tmp_path / cfg.run_name / "metrics.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and "f_loss0" in rows[0]
    pol = ckpt.load_policy(tmp_path / cfg.run_name / "checkpoint")
    assert pol.cfg.algo == algo


@pytest.mark.parametrize("task", ["predator_prey", "keep_away"])
def test_smoke_adversarial_cases(tmp_path, task):
    both = train(tiny(tmp_path, task=task, steps=160), final_eval_episodes=8)
    adv_only = train(tiny(tmp_path, task=task, steps=160, method="base", adv_method="vc"),
                     final_eval_episodes=8)
    assert both["updates"] > 0 and adv_only["updates"] > 0
    pol = ckpt.load_policy(tmp_path / f"{task}_maddpg_owc_base_advvc_s0" / "checkpoint")
    assert [t.method for t in pol.teams] == ["base", "vc"]


def test_same_seed_same_numbers(tmp_path):
    a = train(tiny(tmp_path / "a", steps=240), final_eval_episodes=16)
    b = train(tiny(tmp_path / "b", steps=240), final_eval_episodes=16)
    c = train(tiny(tmp_path / "c", steps=240, seed=1), final_eval_episodes=16)
    name = tiny(tmp_path).run_name
    csv_a = (tmp_path / "a" / name / "metrics.csv").read_text()
    assert csv_a.split("\n", 1)[1].replace(",", "") != ""
    strip = lambda s: [r.split(",")[:2] + r.split(",")[4:] for r in s.splitlines()]  # no times
    assert strip(csv_a) == strip((tmp_path / "b" / name / "metrics.csv").read_text())
    assert a["eval"]["mean_reward"] == b["eval"]["mean_reward"]
    assert c["eval"]["mean_reward"] != a["eval"]["mean_reward"]


def test_resume_continues(tmp_path):
    cfg = tiny(tmp_path, steps=160)
    train(cfg, final_eval_episodes=0)
    cfg2 = tiny(tmp_path, steps=320)
    out = train(cfg2, resume=True, final_eval_episodes=0)
    assert out["env_steps"] == 320
    blob = ckpt.read(tmp_path / cfg.run_name / "checkpoint")
    assert blob["progress"]["env_steps"] == 320
    with pytest.raises(ckpt.CheckpointError, match="mlp_hidden"):
        train(tiny(tmp_path, steps=480, mlp_hidden=16), resume=True, final_eval_episodes=0)


def test_resume_supersedes_what_a_killed_run_logged_past_its_checkpoint(tmp_path):
    """A run killed after its last save had logged steps the resumed run logs again: metrics.csv
    and the TensorBoard curve hold one row per step, the resumed one (not the killed run's)."""
    import csv

    from owc_policy.learning.tb import ScalarWriter, read_run_scalars
    cfg = tiny(tmp_path, steps=160)
    train(cfg, final_eval_episodes=0)  # checkpoint at 160
    run = tmp_path / cfg.run_name
    path = run / "metrics.csv"
    rows = list(csv.DictReader(path.open()))
    with path.open("a") as fh:  # the killed run's step 240, and a row the kill cut short
        fh.write(",".join("240" if k == "env_steps" else "-999" for k in rows[0]) + "\n240,3")
    ScalarWriter(run / "tb").add_scalars(240, {"episodes": -999.0})
    train(tiny(tmp_path, steps=320), resume=True, final_eval_episodes=0)
    got = list(csv.DictReader(path.open()))
    assert [int(r["env_steps"]) for r in got] == [80, 160, 240, 320]
    assert "-999" not in got[2].values()
    curve = read_run_scalars(run / "tb")["episodes"]
    assert [s for s, _ in curve] == [80, 160, 240, 320] and -999.0 not in [v for _, v in curve]
    path.write_text("no header\n")
    with pytest.raises(ResumeError, match="no env_steps header"):  # the CLI: train: error: ...
        train(tiny(tmp_path, steps=480), resume=True, final_eval_episodes=0)


def test_cli_train_and_eval(tmp_path, capsys):
    args = ["--steps", "160", "--num-envs", "8", "--learning-starts", "80", "--batch-size",
            "32", "--mlp-hidden", "32", "--fg-hidden", "32", "--conv-filters", "8",
            "--runs-dir", str(tmp_path), "--progress", "false", "--name", "cli",
            "--final-eval-episodes", "0", "--comm", "full", "--method", "base"]
    train_main(args)
    res = eval_main(["--checkpoint", str(tmp_path / "cli" / "checkpoint"), "--episodes", "30",
                     "--batch-size", "16", "--progress", "false"])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert json.loads(last)["episodes"] == 30 == res["episodes"]
    assert {"success_rate", "ci95", "mean_reward", "arrival_10", "arrival_20"} <= set(res)
    assert res["comm"] == "full" and res["method"] == "base"


def test_one_robot_observation_gives_the_batched_action(tmp_path):
    """The policy node's path (ObservationBuilder, A axis = one robot) acts as the batched env."""
    from owc_sim.core import EnvConfig, ObservationBuilder, make_env
    cfg = tiny(tmp_path, steps=160)
    train(cfg, final_eval_episodes=0)
    pol = ckpt.load_policy(tmp_path / cfg.run_name / "checkpoint")
    env = make_env(EnvConfig(batch_size=1, comm="owc", seed=3))
    obs = env.reset()
    pol.reset()  # every episode starts with reset(), as RobotAgent does on its first step
    full = pol.act(obs)
    for k in range(3):
        ob = ObservationBuilder(k, 3, env.palette)
        msgs = [(j, obs.pos[0, j], float(obs.view_dir[0, j]), obs.self_topology[0, j])
                for j in range(3) if j != k and bool(obs.heard[0, k, -1, j])]
        one = ob.update(obs.scans[0, k, -1], obs.pos[0, k], float(obs.view_dir[0, k]), msgs)
        pol.reset()  # robot k's first step too
        assert torch.allclose(pol.act(one, agents=[k])[0, 0], full[0, k], atol=1e-5)


def test_uint8_env_scans_train_exactly_as_float_ones(tmp_path, monkeypatch):
    # Training's env hands out uint8 scans (evaluate.env_config); the learner converts them at
    # its input. A run on the float scans of the same env must end with the same weights, the
    # same losses and the same evaluation, bit for bit.
    import csv

    from owc_policy.learning import evaluate as ev_mod
    from owc_policy.learning import train as train_mod
    real = ev_mod.env_config
    runs = {}
    for dtype in ("uint8", "float32"):
        def cfg_of(*a, _dtype=dtype, **k):
            c = real(*a, **k)
            c.scan_dtype = _dtype
            return c
        monkeypatch.setattr(ev_mod, "env_config", cfg_of)
        monkeypatch.setattr(train_mod, "env_config", cfg_of)
        cfg = tiny(tmp_path / dtype, steps=240)
        out = train(cfg, final_eval_episodes=16)
        rows = list(csv.DictReader(open(tmp_path / dtype / cfg.run_name / "metrics.csv")))
        pol = ckpt.load_policy(tmp_path / dtype / cfg.run_name / "checkpoint")
        ev = {k: v for k, v in out["eval"].items() if k != "wall_s"}
        runs[dtype] = (ev, [{k: v for k, v in r.items()
                                      if k not in ("wall_s", "steps_per_s")} for r in rows],
                       pol.state_dict())
    (e8, m8, w8), (e32, m32, w32) = runs["uint8"], runs["float32"]
    assert e8 == e32 and m8 == m32
    assert w8.keys() == w32.keys() and all(torch.equal(w8[k], w32[k]) for k in w8)


def train_tiny_vc(tmp_path, *flags: str) -> Path:
    """A 160-step MADDPG + vc run through the CLI (with extra ``flags``); its checkpoint."""
    train_main(["--steps", "160", "--num-envs", "8", "--learning-starts", "80", "--batch-size",
                "32", "--mlp-hidden", "32", "--fg-hidden", "32", "--conv-filters", "8",
                "--runs-dir", str(tmp_path), "--progress", "false", "--name", "vc",
                "--final-eval-episodes", "0", *flags])
    return tmp_path / "vc" / "checkpoint"


def test_g_theta_input_trains_loads_and_refuses_the_entity_aim(tmp_path, capsys):
    """A g that takes the candidate angle trains, its checkpoint rebuilds that g (its S-hat
    layer is 2 columns wider), and the entity aim is refused with a message naming the flag."""
    src = train_tiny_vc(tmp_path, "--g-theta-input")
    pol = ckpt.load_policy(src)
    assert pol.cfg.g_theta_input and pol.teams[0].g.s_in.in_features == pol.spec.n_entities + 2
    common = ["--checkpoint", str(src), "--episodes", "16", "--batch-size", "16",
              "--progress", "false"]
    assert 0.0 <= eval_main(common)["success_rate"] <= 100.0
    with pytest.raises(SystemExit):
        train_main(["--g-theta-input", "--vc-aim", "entity", "--steps", "10"])
    assert "--g-theta-input" in capsys.readouterr().err


def test_eval_can_aim_the_search_at_the_entity(tmp_path):
    """--vc-aim overrides where a vc checkpoint's search turns (acting only), and says so
    (for a view-only g: a g with theta input has no aim to choose)."""
    src = train_tiny_vc(tmp_path, "--g-theta-input", "false")
    common = ["--checkpoint", str(src), "--episodes", "16",
              "--batch-size", "16", "--progress", "false"]
    assert eval_main(common)["vc_aim"] == "view"          # as trained
    assert eval_main(common + ["--vc-aim", "entity"])["vc_aim"] == "entity"
    with pytest.raises(SystemExit):
        eval_main(common + ["--vc-aim", "middle"])


def test_export_can_set_the_search_aim_of_the_copy(tmp_path):
    src = train_tiny_vc(tmp_path, "--g-theta-input", "false")
    dst = ckpt.export(src, tmp_path / "ship", vc_aim="entity")
    cfg, _, pol, blob = ckpt.load(dst)
    assert cfg.vc_aim == "entity" == pol.cfg.vc_aim
    assert blob["progress"]["vc_aim_trained"] == "view"
    ref = ckpt.load(src)[2].state_dict()
    kept = {k: v for k, v in pol.state_dict().items() if ".critic." not in k}  # policy-only
    assert kept and all(torch.equal(v, ref[k]) for k, v in kept.items())  # same networks


def test_eval_and_export_can_score_the_search_on_fs_belief(tmp_path):
    """--vc-score belief (acting only) is applied, reported, refused when unknown, and an
    exported copy keeps it with the networks unchanged; a checkpoint written before the field
    existed reads as map (what it acted with)."""
    src = train_tiny_vc(tmp_path)
    common = ["--checkpoint", str(src), "--episodes", "16",
              "--batch-size", "16", "--progress", "false"]
    assert eval_main(common)["vc_score"] == "map"         # as trained
    assert eval_main(common + ["--vc-score", "belief"])["vc_score"] == "belief"
    with pytest.raises(SystemExit):
        eval_main(common + ["--vc-score", "mean"])
    dst = ckpt.export(src, tmp_path / "ship", vc_score="belief")
    cfg, _, pol, blob = ckpt.load(dst)
    assert cfg.vc_score == "belief" == pol.cfg.vc_score
    assert blob["progress"]["vc_score_trained"] == "map"
    d = {k: v for k, v in json.loads(ckpt.read(src)["config"]).items() if k != "vc_score"}
    assert TrainConfig.from_dict(d).vc_score == "map"
