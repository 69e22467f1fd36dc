"""A run folder's train_config.json written before the bounds loss, the critic's own rate, the
scale-aware value clip and the per-criterion failure ratios reads back as the run trained (those
are also today's defaults); one written with the other values keeps them."""

from __future__ import annotations

import json

from dexplore.learn.train_config import _ADDED_FIELDS, TrainConfig, config_from_json, config_to_json

OLD = {("ppo", "bounds_loss_coef"): 0.0, ("ppo", "critic_learning_rate"): 0.0, ("ppo", "value_clip_scale"): "absolute",
       ("env", "scope_failure_ratio"): "any"}


NEW = {("ppo", "bounds_loss_coef"): 0.01, ("ppo", "critic_learning_rate"): 3e-4,
       ("ppo", "value_clip_scale"): "return_rms", ("env", "scope_failure_ratio"): "per_criterion"}


def test_an_older_run_reads_back_with_the_old_recipe():
    data = json.loads(config_to_json(TrainConfig()))
    for (section, name), value in NEW.items():
        data[section][name] = value
    cfg = config_from_json(json.dumps(data))
    assert config_from_json(config_to_json(cfg)) == cfg  # a run with the other values keeps them
    for (section, name), value in NEW.items():
        assert getattr(getattr(cfg, section), name) == value
        del data[section][name]
    old = config_from_json(json.dumps(data))
    for (section, name), was in OLD.items():
        assert getattr(getattr(old, section), name) == was, name
    # the old values are the read-back rule's own, not only today's defaults
    for key, was in OLD.items():
        assert _ADDED_FIELDS[key] == was, key
