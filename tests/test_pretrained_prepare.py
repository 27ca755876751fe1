"""Pretrained text/speech features end to end: prepare caches them, loaders batch them, a
generator trains on them and the pipeline recomputes them at inference (tiny random models)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gesturegen.config import DataConfig, load_config
from gesturegen.data import prepare as prep
from gesturegen.data.dataset import PreparedDataset, collate, load_clips
from gesturegen.data.features.pretrained_cache import configured_dims, resolve_model_dir
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import read_clip
from helpers_corpus import make_two_corpora

transformers = pytest.importorskip("transformers", reason="the 'text' extra is not installed")

ROOT = Path(__file__).resolve().parents[1]
VOCAB = [
    "[PAD]",
    "[UNK]",
    "[CLS]",
    "[SEP]",
    "[MASK]",
    "go",
    "left",
    "at",
    "the",
    "church",
    "then",
    "right",
    "tower",
    "behind",
    "fount",
    "##ain",
]
DT, DS = 24, 12  # tiny model widths
STAGE_KEYS = ("epochs=1", "steps_per_epoch=2", "batch_size=8", "val_batches=1")


def features_run_config(bert: Path, w2v: Path):
    """The tiny config for a two-stage run (codec, generator) with both pretrained encoders."""
    return load_config(
        "tiny",
        [f"train.{s}.{k}" for s in ("codec", "generator") for k in STAGE_KEYS]
        + [
            "generator.use_apn=false",
            f"data.text_encoder_path={bert}",
            f"data.speech_encoder_path={w2v}",
        ],
    )


def _tiny_bert(d: Path) -> Path:
    import torch

    torch.manual_seed(0)
    d.mkdir(parents=True)
    (d / "vocab.txt").write_text("\n".join(VOCAB) + "\n", "utf-8")
    transformers.BertTokenizerFast.from_pretrained(str(d)).save_pretrained(d)
    cfg = transformers.BertConfig(
        vocab_size=len(VOCAB),
        hidden_size=DT,
        num_hidden_layers=1,
        num_attention_heads=2,
        intermediate_size=32,
        max_position_embeddings=64,
    )
    transformers.BertModel(cfg).save_pretrained(d)
    return d


def _tiny_wav2vec(d: Path) -> Path:
    import torch

    torch.manual_seed(0)
    cfg = transformers.Wav2Vec2Config(
        hidden_size=DS,
        num_hidden_layers=1,
        num_attention_heads=2,
        intermediate_size=16,
        conv_dim=(8, 8),
        conv_stride=(5, 4),
        conv_kernel=(10, 4),
        num_conv_pos_embeddings=8,
        num_conv_pos_embedding_groups=2,
        vocab_size=8,
    )
    transformers.Wav2Vec2Model(cfg).save_pretrained(d)
    return d


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """Models, corpora, a dataset prepared with both encoders and one prepared without."""
    root = tmp_path_factory.mktemp("pretrained_prepare")
    bert, w2v = _tiny_bert(root / "bert"), _tiny_wav2vec(root / "w2v")
    corpora = make_two_corpora(root / "corpus", seconds=4.0, n_annotated=6, n_unannotated=6)
    overrides = [f"train.{s}.{k}" for s in ("codec", "generator") for k in STAGE_KEYS]
    overrides.append("generator.use_apn=false")
    plain_cfg = load_config("tiny", overrides)
    cfg = load_config(
        "tiny",
        overrides + [f"data.text_encoder_path={bert}", f"data.speech_encoder_path={w2v}"],
    )
    prep.prepare_dataset(root / "data", corpora, cfg, progress=False)
    prep.prepare_dataset(root / "plain", corpora, plain_cfg, progress=False)
    return {"root": root, "bert": bert, "w2v": w2v, "cfg": cfg, "corpora": corpora}


def test_prepare_caches_features_per_window(setup):
    data, cfg = setup["root"] / "data", setup["cfg"]
    m = json.loads((data / "manifest.json").read_text())
    assert m["text_feature_dim"] == DT and m["speech_feature_dim"] == DS
    assert m["fields"]["text_features"] == {"shape": [cfg.data.window_frames, DT], "dtype": "<f2"}
    rec = m["pretrained"]
    assert (
        rec["text_features"]["path"] == str(setup["bert"]) and rec["speech_features"]["dim"] == DS
    )
    assert len(rec["text_features"]["model_sha1"]) == 40
    t = cfg.data.window_frames
    for split, info in m["splits"].items():
        text = np.load(data / split / "text_features.npy")
        speech = np.load(data / split / "speech_features.npy")
        assert text.shape == (info["n_windows"], t, DT) and text.dtype == np.float16
        assert speech.shape == (info["n_windows"], t, DS) and speech.dtype == np.float16
        assert np.isfinite(speech).all() and np.abs(speech).sum() > 0
    # window k of a clip holds the clip-level features from its start frame on
    from gesturegen.data.features.pretrained import SpeechFeatureExtractor, TextFeatureExtractor

    entry = load_clips(data)["train"][1]
    clip = read_clip(entry["dir"])
    n = entry["n_frames"]
    want_t = TextFeatureExtractor(setup["bert"]).frame_features(clip.words, n, 15)
    from gesturegen.data.features.audio import resample_audio

    a16 = resample_audio(clip.audio, clip.sample_rate, 16000)
    want_s = SpeechFeatureExtractor(setup["w2v"]).frame_features(a16, n, 15)
    starts = np.load(data / "train" / "start_frame.npy")
    text = np.load(data / "train" / "text_features.npy")
    speech = np.load(data / "train" / "speech_features.npy")
    for w in range(entry["first_window"], entry["first_window"] + entry["n_windows"]):
        s = starts[w]
        np.testing.assert_allclose(text[w], want_t[s : s + t], atol=2e-2, rtol=1e-2)
        np.testing.assert_allclose(speech[w], want_s[s : s + t], atol=2e-2, rtol=1e-2)
    # frames where no word sounds have zero text vectors
    words = np.load(data / "train" / "words.npy")
    assert (text[words == 0] == 0).all() and (np.abs(text[words > 0]).sum(-1) > 0).all()


def test_without_encoders_everything_else_is_identical(setup):
    data, plain = setup["root"] / "data", setup["root"] / "plain"
    for split in ("train", "val", "test"):
        assert not (plain / split / "text_features.npy").exists()
        for f in (plain / split).glob("*.npy"):
            assert f.read_bytes() == (data / split / f.name).read_bytes(), f
    m, p = (json.loads((d / "manifest.json").read_text()) for d in (data, plain))
    for key in ("text_feature_dim", "speech_feature_dim", "pretrained"):
        assert key not in p
        m.pop(key)
    for field in ("text_features", "speech_features"):
        m["fields"].pop(field)
    assert m == p


def test_loader_batches_features_as_float32(setup):
    ds = PreparedDataset(setup["root"] / "data", "train")
    batch = collate([ds[i] for i in range(3)])
    t = ds.manifest["window_frames"]
    assert batch.text_features.shape == (3, t, DT) and batch.speech_features.shape == (3, t, DS)
    assert batch.text_features.dtype == batch.speech_features.dtype == __import__("torch").float32
    assert collate([PreparedDataset(setup["root"] / "plain", "train")[0]]).text_features is None


def test_bad_model_folders_are_user_errors(setup, tmp_path):
    assert prep.check_pretrained_features(DataConfig()) == {}
    dims = configured_dims(
        DataConfig(text_encoder_path=str(setup["bert"]), speech_encoder_path=str(setup["w2v"]))
    )
    assert dims == {"text_features": DT, "speech_features": DS}
    gone = tmp_path / "no_such_model"
    with pytest.raises(UserError, match=f"{gone}.*text_encoder_path.*not found"):
        prep.check_pretrained_features(DataConfig(text_encoder_path=str(gone)))
    with pytest.raises(UserError, match="speech_encoder_path.*no config.json"):
        prep.prepare_dataset(
            tmp_path / "o",
            setup["corpora"],
            load_config(None, [f"data.speech_encoder_path={tmp_path}"]),
        )
    assert not (tmp_path / "o").exists()
    with pytest.raises(UserError, match="no default speech model"):
        resolve_model_dir("speech_features", "default")
    from gesturegen.data.features.pretrained import default_text_model_dir

    if default_text_model_dir() is not None:  # the MiniLM bundle, when installed
        assert resolve_model_dir("text_features", "default") == default_text_model_dir()
        assert configured_dims(DataConfig(text_encoder_path="default")) == {"text_features": 384}


def test_train_and_generate_with_features(setup, tmp_path):
    from gesturegen.pipeline import GenerationRequest, GesturePipeline
    from gesturegen.training.run import train

    # the run refers to copies of the models, so that removing them below is safe
    bert, w2v = tmp_path / "bert", tmp_path / "w2v"
    shutil.copytree(setup["bert"], bert)
    shutil.copytree(setup["w2v"], w2v)
    cfg = features_run_config(bert, w2v)
    run = tmp_path / "run"
    train(run, setup["root"] / "data", cfg, "codec")
    train(run, setup["root"] / "data", cfg, "generator")
    meta = json.loads((run / "meta.json").read_text())
    assert meta["dims"]["text_feature_dim"] == DT and meta["dims"]["speech_feature_dim"] == DS

    pipe = GesturePipeline.from_checkpoint(run)
    assert pipe.required_features() == {"text_features": DT, "speech_features": DS}
    clip = read_clip(load_clips(setup["root"] / "data")["test"][0]["dir"])
    request = GenerationRequest(clip.audio, clip.sample_rate, clip.words, None, clip.speaker, 0)
    res = pipe.generate(request)
    assert abs(len(res.positions) - clip.duration * 15) <= 1 and len(res.chunk_starts) >= 2
    assert res.positions.shape[1:] == (53, 3) and np.isfinite(res.positions).all()
    # the features reach the model: zeroing either stream changes the motion
    real = pipe.pretrained.clip_features
    for field in ("text_features", "speech_features"):

        def zeroed(*args, _f=field, **kw):
            out = real(*args, **kw)
            return {**out, _f: np.zeros_like(out[_f])}

        pipe.pretrained.clip_features = zeroed
        res2 = pipe.generate(request)
        assert not np.allclose(res.directions, res2.directions), field
    pipe.pretrained.clip_features = real
    again = pipe.generate(request)
    np.testing.assert_array_equal(again.positions, res.positions)

    shutil.rmtree(w2v)
    with pytest.raises(UserError, match=f"{w2v}.*not found"):
        GesturePipeline.from_checkpoint(run)
