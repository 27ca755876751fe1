import dataclasses

import pytest

from gesturegen.config import ConfigError, config_to_dict, load_config


def test_defaults_and_overrides(tmp_path):
    cfg = load_config(
        None, ["train.generator.lr=3e-4", "data.stride=4", "generator.use_labels=false"]
    )
    assert cfg.train.generator.lr == pytest.approx(3e-4) and isinstance(
        cfg.train.generator.lr, float
    )
    assert cfg.data.stride == 4 and cfg.generator.use_labels is False
    assert cfg.data.window_frames == cfg.data.seed_frames + cfg.data.gen_frames


def test_unknown_key_names_dotted_path(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("data:\n  stride: 8\n  strid: 3\n")
    with pytest.raises(ConfigError, match="data.strid"):
        load_config(p)


def test_wrong_type_names_dotted_path():
    with pytest.raises(ConfigError, match="data.stride"):
        load_config(None, ["data.stride=fast"])
    with pytest.raises(ConfigError, match="generator.use_labels"):
        load_config(None, ["generator.use_labels=3"])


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


def test_packaged_configs_match_repository_configs():
    """`gesturegen demo` reads the packaged copies; they must not drift from configs/."""
    from pathlib import Path

    from gesturegen.experiments.demo import packaged_config

    root = Path(__file__).resolve().parents[1] / "configs"
    for name in ("tiny", "paper"):
        assert packaged_config(name).read_text() == (root / f"{name}.yaml").read_text()
        load_config(packaged_config(name))


def test_paper_config_holds_the_paper_values():
    from pathlib import Path

    cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "paper.yaml")
    g = cfg.train.generator
    assert (g.batch_size, g.lr, cfg.loss.regression, cfg.loss.gan) == (190, 2e-5, 20.0, 2.0)
    assert (cfg.data.fps, cfg.data.gen_frames, cfg.data.seed_frames, cfg.generator.hidden) == (
        15,
        30,
        4,
        500,
    )
    assert (cfg.train.dropout_step, cfg.train.dropout_every, cfg.train.dropout_max) == (
        0.05,
        25,
        0.3,
    )
    assert cfg.data.annotated_ratio == 0.2 and cfg.generator.label_drop_prob == 0.25
