"""``analyze-features`` on a run trained with pretrained text and speech features.

The feature analysis goes through the pipeline's one chunk loop, so the pretrained features
reach the generator there too (the removed batched copy forgot them and raised). Tiny random
BERT and wav2vec2 encoders from ``test_pretrained_prepare``; one epoch of two steps per stage.
"""

from __future__ import annotations

import math

import pytest

pytest.importorskip("transformers", reason="the 'text' extra is not installed")

from gesturegen.data.prepare import prepare_dataset  # noqa: E402
from gesturegen.evaluation.feature_analysis import analyze_features  # noqa: E402
from gesturegen.pipeline import GesturePipeline  # noqa: E402
from gesturegen.training.run import train  # noqa: E402
from helpers_corpus import make_two_corpora  # noqa: E402
from test_pretrained_prepare import (  # noqa: E402
    DS,
    DT,
    _tiny_bert,
    _tiny_wav2vec,
    features_run_config,
)


def test_analyze_features_on_a_run_with_pretrained_features(tmp_path):
    bert, w2v = _tiny_bert(tmp_path / "bert"), _tiny_wav2vec(tmp_path / "w2v")
    corpora = make_two_corpora(tmp_path / "corpus", seconds=4.0, n_annotated=6, n_unannotated=6)
    cfg = features_run_config(bert, w2v)
    data, run = tmp_path / "data", tmp_path / "run"
    prepare_dataset(data, corpora, cfg, progress=False)
    train(run, data, cfg, "codec")
    train(run, data, cfg, "generator")
    pipe = GesturePipeline.from_checkpoint(run)
    assert pipe.required_features() == {"text_features": DT, "speech_features": DS}

    result = analyze_features(
        run, data, tmp_path / "fa", interval_s=4.0, max_values=1, batch_size=4, progress=False
    )
    card = result["config_card"]
    assert card["n_intervals"] >= 1 and card["n_variants"] > 0
    assert (tmp_path / "fa" / "distances.csv").stat().st_size > 0
    assert all(math.isfinite(g["mean"]) for g in result["groups"])
