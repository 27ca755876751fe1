import dataclasses

import pytest

from gesturegen.config import (
    PACKAGED_CONFIGS,
    ConfigError,
    config_to_dict,
    load_config,
    packaged_config_path,
    packaged_config_text,
)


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


def test_packaged_configs_load_by_path_and_by_bare_name():
    """One copy of each config, shipped as package data; `--config tiny` names it."""
    for name in PACKAGED_CONFIGS:
        path = packaged_config_path(name)
        assert path.is_file() and path.read_text() == packaged_config_text(name)
        assert load_config(name) == load_config(path)
        assert load_config(name).name == name
    with pytest.raises(ConfigError, match="no packaged config"):
        packaged_config_path("huge")
    with pytest.raises(ConfigError, match="config file not found"):
        load_config("huge")


def test_config_show_prints_the_packaged_yaml(capsys):
    from gesturegen.cli import main

    for name in PACKAGED_CONFIGS:
        assert main(["config", "show", name]) == 0
        assert capsys.readouterr().out == packaged_config_text(name)


def test_config_write_refuses_to_overwrite_without_force(tmp_path, capsys):
    from gesturegen.cli import main

    out = tmp_path / "mine.yaml"
    assert main(["config", "write", "tiny", str(out)]) == 0
    assert out.read_text() == packaged_config_text("tiny")
    assert load_config(out) == load_config("tiny")
    capsys.readouterr()
    out.write_text("edited\n")
    assert main(["config", "write", "paper", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gesturegen config: error: ")
    assert str(out) in err[0] and "--force" in err[0]
    assert out.read_text() == "edited\n"  # untouched
    assert main(["config", "write", "paper", str(out), "--force"]) == 0
    assert out.read_text() == packaged_config_text("paper")
    assert [p.name for p in tmp_path.iterdir()] == ["mine.yaml"]  # no temporary file left


def test_editing_a_written_config_changes_the_loaded_config(tmp_path):
    from gesturegen.cli import main

    out = tmp_path / "edit.yaml"
    assert main(["config", "write", "tiny", str(out)]) == 0
    base = load_config(out)
    line = f"  gan_warmup_epochs: {base.train.gan_warmup_epochs}\n"
    text = out.read_text()
    assert text.count(line) == 1
    out.write_text(text.replace(line, "  gan_warmup_epochs: 3\n"))
    edited = load_config(out)
    assert base.train.gan_warmup_epochs != 3 and edited.train.gan_warmup_epochs == 3
    assert edited == dataclasses.replace(
        base, train=dataclasses.replace(base.train, gan_warmup_epochs=3)
    )
    assert load_config("tiny") == base  # the packaged copy is untouched


def test_paper_config_holds_the_paper_values():
    cfg = load_config(packaged_config_path("paper"))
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


def test_every_config_key_is_read_outside_config_py():
    """A key that nothing reads is a dead switch: each field of every config section must be
    read somewhere in the package outside ``config.py``: as an attribute (``x.name`` in code,
    not in a docstring or comment) or by its bare name as a string (``getattr(x, "name")``)."""
    import ast
    from pathlib import Path

    import gesturegen
    from gesturegen.config import ExperimentConfig

    pkg = Path(gesturegen.__file__).parent
    read = set()
    for path in pkg.rglob("*.py"):
        if path.name == "config.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute):
                read.add(node.attr)
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                read.add(node.value)
    unread = []

    def walk(cls, prefix: str) -> None:
        for f in dataclasses.fields(cls):
            value = getattr(cls(), f.name)
            if dataclasses.is_dataclass(value):
                walk(type(value), f"{prefix}{f.name}.")
            elif f.name not in read:
                unread.append(prefix + f.name)

    walk(ExperimentConfig, "")
    assert not unread, f"config keys nothing reads: {unread}"


def test_an_empty_override_clears_a_text_key():
    """``--set recognizer.corpus=`` (YAML reads the empty value as null) gives "", the key's
    "none", instead of a type error."""
    cfg = load_config(None, ["recognizer.corpus=/some/where"])
    assert cfg.recognizer.corpus == "/some/where"
    assert load_config(None, ["recognizer.corpus=/x", "recognizer.corpus="]).recognizer.corpus == ""
