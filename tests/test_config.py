import dataclasses

import pytest

from gesturegen.config import ConfigError, config_to_dict, load_config


def test_defaults_and_overrides(tmp_path):
    cfg = load_config(None, ["train.generator.lr=3e-4", "data.stride=4", "model.use_labels=false"])
    assert cfg.train.generator.lr == pytest.approx(3e-4) and isinstance(cfg.train.generator.lr, float)
    assert cfg.data.stride == 4 and cfg.model.use_labels is False
    assert cfg.data.window_frames == cfg.data.seed_frames + cfg.data.gen_frames


def test_unknown_key_names_dotted_path(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("data:\n  stride: 8\n  strid: 3\n")
    with pytest.raises(ConfigError, match="data.strid"):
        load_config(p)


def test_wrong_type_names_dotted_path():
    with pytest.raises(ConfigError, match="data.stride"):
        load_config(None, ["data.stride=fast"])
    with pytest.raises(ConfigError, match="model.use_labels"):
        load_config(None, ["model.use_labels=3"])


def test_yaml_round_trip(tmp_path):
    import yaml

    cfg = load_config(None, ["name=x", "train.seed=7"])
    p = tmp_path / "r.yaml"
    p.write_text(yaml.safe_dump(config_to_dict(cfg)))
    assert load_config(p) == cfg


def test_frozen():
    cfg = load_config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.train.lr = 1.0  # type: ignore[misc]
