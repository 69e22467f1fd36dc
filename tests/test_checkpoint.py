"""Checkpoint files: atomic replace, weights_only loading, RNG round trip, `latest`."""

from __future__ import annotations

import random
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from dexplore.learn.checkpoint import (capture_rng_state, latest_checkpoint, load_checkpoint, restore_rng_state,
                                       save_checkpoint, write_latest)
from dexplore.learn.errors import CheckpointError


def test_crash_mid_write_keeps_previous(tmp_path: Path, monkeypatch):
    path = tmp_path / "model.pt"
    save_checkpoint(path, {"iteration": 1, "w": torch.arange(4.0)})
    real_save = torch.save

    def torn_save(obj, f):  # the temp file exists and gets half a checkpoint, then the "crash"
        real_save(obj, f)
        f.seek(0)
        f.truncate(17)
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", torn_save)
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(path, {"iteration": 2, "w": torch.zeros(4)})
    monkeypatch.setattr(torch, "save", real_save)
    ck = load_checkpoint(path)
    assert ck["iteration"] == 1 and torch.equal(ck["w"], torch.arange(4.0))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.pt"]  # no temp file left behind


class Evil:
    """A class instance in a checkpoint: a weights_only load must refuse to build it."""


def test_weights_only_refuses_arbitrary_objects(tmp_path: Path):
    bad = tmp_path / "bad.pt"
    torch.save({"obj": Evil()}, bad)
    with pytest.raises(CheckpointError, match="bad.pt"):
        load_checkpoint(bad)
    torn = tmp_path / "torn.pt"
    torn.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(CheckpointError, match="torn.pt"):
        load_checkpoint(torn)
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "missing.pt")


def test_rng_state_round_trip_through_weights_only_file(tmp_path: Path):
    torch.manual_seed(3)
    np.random.seed(4)
    random.seed(5)
    np.random.normal()  # leaves a cached gaussian half in numpy's legacy state
    save_checkpoint(tmp_path / "rng.pt", {"rng": capture_rng_state()})
    expect = (torch.rand(3), np.random.rand(3), np.random.normal(), [random.random() for _ in range(3)])
    restore_rng_state(load_checkpoint(tmp_path / "rng.pt")["rng"])
    got = (torch.rand(3), np.random.rand(3), np.random.normal(), [random.random() for _ in range(3)])
    assert torch.equal(expect[0], got[0]) and np.array_equal(expect[1], got[1])
    assert expect[2] == got[2] and expect[3] == got[3]


def test_latest_pointer(tmp_path: Path):
    assert latest_checkpoint(tmp_path) is None
    for i in (1, 2):
        save_checkpoint(tmp_path / f"model_{i}.pt", {"iteration": i})
        write_latest(tmp_path, f"model_{i}.pt")
    assert latest_checkpoint(tmp_path) == tmp_path / "model_2.pt"
    (tmp_path / "model_2.pt").unlink()
    with pytest.raises(CheckpointError, match="model_2.pt"):
        latest_checkpoint(tmp_path)


def test_policy_export_acts_like_the_checkpoint_and_drops_the_critic(tmp_path: Path):
    from dexplore.learn.policy_file import export_policy, load_policy
    from dexplore.learn import ActorCritic, EmpiricalNormalizer, PPOConfig
    from dexplore.learn.config import config_to_dict

    cfg = PPOConfig(actor_hidden_dims=(16, 8), critic_hidden_dims=(32, 32))
    torch.manual_seed(0)
    ac = ActorCritic(5, 3, cfg.actor_hidden_dims, cfg.critic_hidden_dims, cfg.activation)
    with torch.no_grad():
        for p in ac.actor.parameters():
            p.normal_(0.0, 0.5)  # not the near-zero output layer of a fresh policy
    norm = EmpiricalNormalizer(5)
    norm.train()
    norm.update(torch.randn(64, 5) * 3.0 + 1.0)
    full = tmp_path / "run/checkpoints/model_000007.pt"
    save_checkpoint(full, {"format_version": 1, "iteration": 7, "model": ac.state_dict(), "normalizer": norm.state_dict(),
                           "ppo": {"optimizer": {"big": torch.zeros(1000)}}, "config": {"ppo": config_to_dict(cfg)}})
    slim = export_policy(full, tmp_path / "export/policy.pt")
    ck = load_checkpoint(slim)
    assert ck["policy_only"] and ck["iteration"] == 7 and "ppo" not in ck
    assert not any(k.startswith("critic.") for k in ck["model"]) and "log_std" in ck["model"]
    obs = torch.randn(10, 5) * 3.0
    a_full = load_policy(full, "cpu")[0](obs)
    a_slim = load_policy(slim, "cpu")[0](obs)
    assert a_full.abs().max() > 0.05 and torch.equal(a_full, a_slim)
    # a policy-only file whose actor does not fit its config names the file
    ck["model"].pop("actor.0.bias")
    save_checkpoint(slim, ck)
    with pytest.raises(CheckpointError, match=r"policy.pt: policy-only file does not match.*actor.0.bias"):
        load_policy(slim, "cpu")


def test_load_policy_refuses_a_malformed_checkpoint_naming_the_file(tmp_path: Path, capsys):
    # dexplore-eval (and the viewer, bench_train.py) load policies with load_policy: a file whose
    # parts do not fit together is a user error naming the file and the part, not a traceback
    from dexplore.cli.evaluate import main
    from dexplore.learn.policy_file import load_policy
    from dexplore.learn.train_config import TrainConfig, config_to_json
    from dexplore.learn import ActorCritic, EmpiricalNormalizer, PPOConfig
    from dexplore.learn.config import config_to_dict

    cfg = PPOConfig(actor_hidden_dims=(16, 8), critic_hidden_dims=(32, 32))
    ac = ActorCritic(5, 3, cfg.actor_hidden_dims, cfg.critic_hidden_dims, cfg.activation)
    good = {"format_version": 1, "iteration": 1, "model": ac.state_dict(), "normalizer": EmpiricalNormalizer(5).state_dict(),
            "config": {"ppo": config_to_dict(cfg)}}
    path = tmp_path / "run/checkpoints/model_000001.pt"
    save_checkpoint(path, good)
    load_policy(path, "cpu")  # the consistent file loads
    bad = {
        "its observation normalizer does not fit its actor": dict(good, normalizer=EmpiricalNormalizer(7).state_dict()),
        "its weights do not match its network config": dict(good, config={"ppo": config_to_dict(
            PPOConfig(actor_hidden_dims=(16, 16), critic_hidden_dims=(32, 32)))}),
        "not a dexplore training or policy checkpoint": {"iteration": 3, "model": {}},
    }
    for problem, ck in bad.items():
        save_checkpoint(path, ck)
        with pytest.raises(CheckpointError, match=rf"model_000001.pt: {problem}"):
            load_policy(path, "cpu")
    # through the CLI: one line on stderr, exit status 2
    (tmp_path / "run/train_config.json").write_text(config_to_json(TrainConfig()))
    save_checkpoint(path, bad["its observation normalizer does not fit its actor"])
    assert main([str(path), "--device", "cpu"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dexplore-eval: error: ") and "model_000001.pt: its observation normalizer" in err
    assert "Traceback" not in err


def test_a_checkpoint_outside_its_run_asks_for_config(tmp_path: Path):
    # checkpoints hold the learner's configs only: the task settings come from the run's
    # train_config.json, next to checkpoints/ or named with --config
    import dataclasses

    from dexplore.learn.errors import RunFolderError
    from dexplore.learn.run_folder import resolve_run
    from dexplore.learn.train_config import PresetError, TrainConfig, config_to_json

    with pytest.raises(CheckpointError, match=rf"^no checkpoint found at {re.escape(str(tmp_path / 'none'))}$"):
        resolve_run(tmp_path / "none")
    lone = tmp_path / "elsewhere/policy.pt"
    save_checkpoint(lone, {"format_version": 1, "iteration": 1, "model": {}})
    with pytest.raises(RunFolderError) as e:
        resolve_run(lone)
    msg = str(e.value)
    assert msg.startswith(f"{lone} is not in a run folder")
    assert str((lone.parent.parent / "train_config.json").resolve()) in msg and "--config" in msg
    with pytest.raises(PresetError, match=r"^--config .*missing.json: no such file"):
        resolve_run(lone, tmp_path / "missing.json")
    cfg = dataclasses.replace(TrainConfig(), max_sequences=7)
    (tmp_path / "kept.json").write_text(config_to_json(cfg))
    run_dir, ckpt, got = resolve_run(lone, tmp_path / "kept.json")
    assert ckpt == lone and got.max_sequences == 7
    # a config that parses but holds an invalid value is refused, naming the file and the field
    (tmp_path / "broken.json").write_text(config_to_json(dataclasses.replace(
        TrainConfig(), env=dataclasses.replace(TrainConfig().env, action_smoothing=1.5))))
    with pytest.raises(PresetError, match=r"^\S*broken.json: .*action_smoothing"):
        resolve_run(lone, tmp_path / "broken.json")
    # inside a run folder the message names the run's file, without the layout hint
    inside = tmp_path / "run/checkpoints/model_000001.pt"
    save_checkpoint(inside, {"format_version": 1, "iteration": 1, "model": {}})
    with pytest.raises(RunFolderError) as e:
        resolve_run(inside)
    assert "not in a run folder" not in str(e.value)
    assert str((tmp_path / "run/train_config.json").resolve()) in str(e.value)


def test_a_checkpoint_of_another_observation_layout_is_refused_naming_the_file(tmp_path: Path, capsys):
    # D at every hand body grew the observation row: a policy trained on the D-at-keypoints
    # layout must fail at load time with one line naming its file, not inside the first step
    import dataclasses

    from dexplore.assets import load_hand
    from dexplore.cli.evaluate import main
    from dexplore.learn.train_config import TrainConfig, config_to_json
    from dexplore.env import EnvConfigError
    from dexplore.env.hand_points import check_policy_inputs, observation_layout, surface_points
    from dexplore.learn import ActorCritic, EmpiricalNormalizer, PPOConfig
    from dexplore.learn.config import config_to_dict

    cfg = TrainConfig()
    hand = load_hand(cfg.env.hand)
    layout = observation_layout(hand, cfg.env.horizons)
    new = layout[-1][1] + layout[-1][2]
    extra = len(surface_points(hand)) - len(hand.keypoints)
    assert extra >= 12 and dict((n, z) for n, _, z in layout)["surf_vec"] == 3 * len(surface_points(hand))
    old = new - 3 * extra  # the row with D at the keypoints only
    check_policy_inputs("fits.pt", new, hand, cfg.env.horizons)  # the current layout passes
    with pytest.raises(EnvConfigError, match=rf"^old.pt: the policy takes {old} observations, the inspire env"):
        check_policy_inputs("old.pt", old, hand, cfg.env.horizons)
    ppo = PPOConfig(actor_hidden_dims=(16, 8), critic_hidden_dims=(16, 8))
    ac = ActorCritic(old, hand.num_actions, ppo.actor_hidden_dims, ppo.critic_hidden_dims, ppo.activation)
    path = tmp_path / "run/checkpoints/model_000001.pt"
    save_checkpoint(path, {"format_version": 1, "iteration": 1, "model": ac.state_dict(),
                           "normalizer": EmpiricalNormalizer(old).state_dict(), "config": {"ppo": config_to_dict(ppo)}})
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, device="cpu"))
    (tmp_path / "run/train_config.json").write_text(config_to_json(cfg))
    assert main([str(path), "--device", "cpu"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"dexplore-eval: error: {path}: the policy takes {old} observations") and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "run/eval").exists()
