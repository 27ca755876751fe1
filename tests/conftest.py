"""Shared test fixtures. Real-data fixtures live in ../shared/fixtures (skip when absent)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(os.environ.get("GESTUREGEN_FIXTURES", ROOT.parent / "shared" / "fixtures"))
# pretrained-feature cache of the tests: a fresh folder per session, never the user's home
os.environ.setdefault("GESTUREGEN_CACHE_DIR", tempfile.mkdtemp(prefix="gesturegen-test-cache-"))
# one torch thread per test process (training would take every core: pytest-xdist already
# runs one worker per core); inherited by the CLI subprocesses the tests start
os.environ.setdefault("GESTUREGEN_THREADS", "1")


# Overrides for an embedder stage of one step (the FGD network is not what such a test checks).
ONE_STEP_EMBEDDER = (
    "embedder.latent=8",
    "embedder.channels=[8,8]",
    "embedder.norm_groups=4",
    "embedder.fc_hidden=16",
    "embedder.decoder_hidden=8",
    "embedder.decoder_layers=1",
    "train.embedder.epochs=1",
    "train.embedder.steps_per_epoch=1",
)


def fixture_path(*parts: str) -> Path:
    """Path inside the shared real-data fixtures; skips the test when it is absent."""
    p = FIXTURES.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"real-data fixture {p} not available (../shared/fixtures absent)")
    return p


@pytest.fixture(autouse=True, scope="session")
def _single_thread():
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A synthetic corpus, its prepared dataset and a tiny model trained on it (all stages).

    Shared by the pipeline, steering and evaluation tests (one xdist group): about three
    minutes on one core.
    Returns ``(corpus_dir, data_dir, run_dir)``.
    """
    from gesturegen.config import load_config, packaged_config_path
    from gesturegen.corpora.synthetic import synthesize_corpora
    from gesturegen.data.prepare import prepare_dataset
    from gesturegen.training.run import train

    cached = os.environ.get("GESTUREGEN_TEST_TINY_RUN")  # development only: reuse a built run
    if cached and (Path(cached) / "run" / "meta.json").exists():
        root = Path(cached)
        return root / "corpus", root / "data", root / "run"
    root = tmp_path_factory.mktemp("tiny_run")
    synthesize_corpora(
        root / "corpus",
        annotated_clips=16,
        unannotated_clips=16,
        speakers=4,
        seconds=16.0,
        seed=0,
        progress=False,
    )
    cfg = load_config(packaged_config_path("tiny"), ["train.embedder.epochs=3"])
    corpora = [("saga", root / "corpus" / "saga"), ("bige", root / "corpus" / "bige")]
    prepare_dataset(root / "data", corpora, cfg, progress=False)
    train(root / "run", root / "data", cfg, "all")
    if cached and not Path(cached).exists():
        import shutil

        shutil.copytree(root, cached)
    return root / "corpus", root / "data", root / "run"
