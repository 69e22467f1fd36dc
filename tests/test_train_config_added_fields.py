"""A run folder's train_config.json written before the bounds loss, the critic's own rate, the
scale-aware value clip and the per-criterion failure ratios reads back as the run trained."""

from __future__ import annotations

import json

from dexplore.learn.train_config import TrainConfig, config_from_json, config_to_json

OLD = {("ppo", "bounds_loss_coef"): 0.0, ("ppo", "critic_learning_rate"): 0.0, ("ppo", "value_clip_scale"): "absolute",
       ("env", "scope_failure_ratio"): "any"}


def test_an_older_run_reads_back_with_the_old_recipe():
    cfg = TrainConfig()
    data = json.loads(config_to_json(cfg))
    assert config_from_json(json.dumps(data)) == cfg  # a new run keeps its new defaults
    for (section, name), was in OLD.items():
        assert getattr(getattr(cfg, section), name) != was  # the defaults changed
        del data[section][name]
    old = config_from_json(json.dumps(data))
    for (section, name), was in OLD.items():
        assert getattr(getattr(old, section), name) == was, name
