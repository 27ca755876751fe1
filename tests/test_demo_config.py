"""The demo's choice of config and its schedule (the demo itself is run by `make demo`)."""

import pytest

from gesturegen.config import load_config
from gesturegen.experiments.demo import PRETRAINED_DEMO_SCHEDULE, demo_config


def test_demo_schedule_is_applied_to_the_pretrained_config_only():
    path, line, overrides = demo_config()
    if "tiny_pretrained" not in str(path):
        assert overrides == () and "pip install" in line
        pytest.skip("the asr and text extras are not installed: the demo trains tiny")
    assert overrides == PRETRAINED_DEMO_SCHEDULE and "demo schedule" in line
    base, demo = load_config(path), load_config(path, list(overrides))
    assert demo.train.generator.epochs == 10 < base.train.generator.epochs
    assert demo.train.gan_warmup_epochs < demo.train.generator.epochs
    # the recognisers train for the config's epochs, capped in steps per epoch
    assert demo.train.recognizer.epochs == base.train.recognizer.epochs
    assert demo.train.recognizer.steps_per_epoch < base.train.recognizer.steps_per_epoch or (
        base.train.recognizer.steps_per_epoch == 0
    )
    assert demo.train.codec.epochs < base.train.codec.epochs
    # everything else is the packaged config
    assert demo.data == base.data and demo.generator == base.generator
