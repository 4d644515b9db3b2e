"""PPO end to end: a 2,000-step run trains, saves, resumes, reloads and evaluates."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from baselines import ppo
from baselines.evaluate import evaluate
from zerohoi_env.envs.registration import VERSION


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo") / "BoxHold"
    config = ppo.preset("cpu", n_steps=256, batch_size=128, n_epochs=2, net_arch=[64, 64])
    res = ppo.train("BoxHold", 1024, out, n_envs=2, seed=0, config=config, progress=False)
    return out, config, res


def test_training_writes_checkpoints_curve_and_policy_only_weights(run):
    out, config, res = run
    assert res.num_timesteps == 1024
    for rel in ("config.json", "curve.json", "checkpoints/last.zip", "checkpoints/last.obsnorm.npz", "best.pt", "best.json", "last.pt"):
        assert (out / rel).is_file(), rel
    curve = json.loads((out / "curve.json").read_text())["rows"]
    assert [r["timesteps"] for r in curve] == [512, 1024]
    tensors = torch.load(out / "last.pt", weights_only=True)
    assert not any(k.startswith(("mlp_extractor.value_net", "value_net")) for k in tensors)
    obs_dim = sum(size for _, size in ppo.current_obs_layout(config.env_version))
    assert config.env_version == VERSION and obs_dim == 470  # trained on the latest env
    assert tensors["mlp_extractor.policy_net.0.weight"].shape == (64, obs_dim)


def test_resume_continues_to_the_new_total(run):
    out, config, _ = run
    # One in-process worker here: the resumed total, not the worker count, is under test.
    res = ppo.train("BoxHold", 2048, out, n_envs=1, seed=0, config=config, progress=False)
    assert res.num_timesteps == 2048
    assert [r["timesteps"] for r in res.curve] == [512, 1024, 1280, 1536, 1792, 2048]
    with pytest.raises(ValueError, match="another configuration"):
        ppo.train("BoxHold", 4096, out, config=ppo.preset("cpu"), progress=False)


def test_exported_policy_acts_like_the_sb3_model(run):
    from stable_baselines3 import PPO

    out, config, _ = run
    model = PPO.load(out / "checkpoints" / "last.zip", device="cpu")
    loaded = ppo.load_policy(out / "last.pt")
    assert loaded.env_version == config.env_version
    norm = loaded.normalizer
    obs_dim = sum(size for _, size in ppo.current_obs_layout(config.env_version))
    obs = np.random.default_rng(0).normal(0.0, 1.0, (5, obs_dim)).astype(np.float32)
    want, _ = model.predict(norm(obs), deterministic=True)
    got = np.stack([loaded.act(o) for o in obs])
    np.testing.assert_allclose(got, want, atol=1e-5)
    from_zip = ppo.load_policy(out / "checkpoints" / "last.zip")
    np.testing.assert_allclose(np.stack([from_zip.act(o) for o in obs]), want, atol=1e-5)


def test_a_trained_checkpoint_evaluates(run):
    out, _, _ = run
    res = evaluate("BoxHold", f"ppo:{out / 'best.pt'}", seed=0)
    assert res.outcome["episode_len"] >= 1 and res.motion.has_rotations
    assert res.scores["MPJPE"]["value"] is not None


def test_presets_hold_the_papers_numbers_and_bad_overrides_are_refused():
    paper = ppo.PRESETS["paper"]
    assert (paper.net_arch, paper.activation, paper.learning_rate, paper.gamma, paper.ent_coef, paper.clip_range, paper.learn_std) == (
        (1024, 512),
        "relu",
        2e-5,
        0.99,
        0.01,
        0.2,
        False,
    )
    with pytest.raises(ValueError, match="activation"):
        ppo.preset("cpu", activation="sigmoid")
    with pytest.raises(ValueError, match="preset"):
        ppo.preset("gpu")


def test_ship_writes_weights_and_a_record_compared_with_pd_playback(run, tmp_path):
    from baselines.ship import ship

    out, _, _ = run
    target = ship(out, "BoxHold", seeds=1, init_noise=0.02, command="zerohoi train --task BoxHold", dest=tmp_path)
    record = json.loads(target.with_suffix(".json").read_text())
    assert target.stat().st_size < 5 * 1024 * 1024
    assert record["training"]["command"] == "zerohoi train --task BoxHold"
    # The shipped checkpoint is the best one: its step count is one of the curve's rows.
    assert record["training"]["timesteps"] in [r["timesteps"] for r in record["training"]["curve"]]
    comp = record["comparison"]
    assert set(comp["mean"]) == {"ppo", "pd-playback"} and comp["per_seed"]["pd-playback"][0]["seed"] == 0
    pd = evaluate("BoxHold", "pd-playback", seed=0, init_noise=0.02)
    assert comp["per_seed"]["pd-playback"][0]["MPJPE"] == pytest.approx(pd.scores["MPJPE"]["value"])
    # The ppo row and the verdict, recomputed from the shipped weights themselves.
    mine = evaluate("BoxHold", f"ppo:{target}", seed=0, init_noise=0.02)
    assert comp["per_seed"]["ppo"][0]["MPJPE"] == pytest.approx(mine.scores["MPJPE"]["value"])
    assert comp["beats_pd_playback"]["MPJPE"] == (mine.scores["MPJPE"]["value"] < pd.scores["MPJPE"]["value"])
    row = comp["per_seed"]["pd-playback"][0]
    if row["common_frames"] == pd.motion.num_frames:
        assert row["MPJPE_common_frames"] == pytest.approx(pd.scores["MPJPE"]["value"])
    with pytest.raises(ValueError, match="no shipped PPO policy"):
        ppo.shipped_policy_path("NoSuchTask")


def test_a_policy_from_another_observation_layout_is_refused(run, tmp_path):
    import shutil

    out, _, _ = run
    shutil.copy(out / "last.pt", tmp_path / "p.pt")
    meta = json.loads((out / "last.json").read_text())
    assert meta["obs_layout"] == ppo.current_obs_layout()
    meta["obs_layout"] = meta["obs_layout"][::-1]
    (tmp_path / "p.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="observation layout"):
        ppo.load_policy(tmp_path / "p.pt")


def test_a_resume_at_the_total_already_reached_trains_nothing(run):
    out, config, _ = run
    done = ppo.train("BoxHold", 1024, out, n_envs=1, seed=0, config=config, progress=False)
    # The fixture's run (or the resume test's) already reached at least 1,024 steps.
    assert done.trained_timesteps == 0 and done.num_timesteps >= 1024


def test_sigterm_is_an_interrupt_within_the_block_only():
    import os
    import signal

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt), ppo.sigterm_as_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(100):  # the handler runs between bytecodes
            pass
    assert signal.getsignal(signal.SIGTERM) is before
