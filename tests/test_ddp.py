"""Two-process DDP on CPU (gloo) under ``torch.distributed.run``: sharded data, equal weights.

One ``torchrun --standalone --nproc_per_node=2 -m gesturegen train ... --stage all`` run with
a few steps per stage and ``GESTUREGEN_RECORD_RANKS=1``: every rank writes
``RUN/ranks/<stage>.rank<r>.json`` (dataset indices it consumed, digests of its final
trainable weights). The generator stage runs with the GAN term from its first step, so the
critic's double backward goes through DDP too.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch.distributed as dist

from gesturegen.cli import main
from gesturegen.config import load_config
from gesturegen.data.dataset import MixedCorpusSampler, PreparedDataset

ROOT = Path(__file__).resolve().parents[1]
TINY = "tiny"
STEPS = {"codec": 3, "apn": 2, "generator": 3}
# codec and generator: one short epoch (validation, broadcast decision, restore of the best
# epoch); apn: stopped mid-epoch by max_steps
SETS = [
    "train.accelerator=cpu",
    "train.devices=2",
    "train.codec.batch_size=8",
    "train.codec.epochs=1",
    "train.codec.steps_per_epoch=3",
    "train.apn.batch_size=4",
    "train.apn.max_steps=2",
    "train.embedder.batch_size=8",
    "train.embedder.max_steps=1",
    "train.generator.batch_size=8",
    "train.generator.epochs=1",
    "train.generator.steps_per_epoch=3",
    "train.gan_warmup_epochs=0",
]

pytestmark = pytest.mark.skipif(not dist.is_gloo_available(), reason="gloo backend unavailable")


@pytest.fixture(scope="module")
def ddp_run(tmp_path_factory) -> tuple[Path, Path, subprocess.CompletedProcess]:
    from gesturegen.corpora.synthetic import synthesize_corpora

    root = tmp_path_factory.mktemp("ddp")
    # 88 training windows (44 annotated): 5 batches of 8 per rank and epoch (apn: of 4)
    synthesize_corpora(
        root / "raw",
        annotated_clips=8,
        unannotated_clips=8,
        speakers=2,
        seconds=8.0,
        seed=1,
        progress=False,
    )
    data = root / "prepared"
    assert (
        main(
            [
                "prepare",
                str(data),
                "--corpus",
                f"saga={root / 'raw' / 'saga'}",
                "--corpus",
                f"bige={root / 'raw' / 'bige'}",
                "--config",
                TINY,
            ]
        )
        == 0
    )
    run = root / "run"
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc_per_node=2",
        "-m",
        "gesturegen",
        "train",
        str(run),
        "--data",
        str(data),
        "--config",
        TINY,
        "--stage",
        "all",
    ]
    for s in SETS:
        cmd += ["--set", s]
    env = {**os.environ, "GESTUREGEN_RECORD_RANKS": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return run, data, proc


def _records(run: Path, stage: str) -> list[dict]:
    return [json.loads((run / "ranks" / f"{stage}.rank{r}.json").read_text()) for r in (0, 1)]


@pytest.mark.parametrize("stage", ["codec", "apn", "generator"])
def test_ranks_see_their_own_shard_and_end_with_identical_weights(ddp_run, stage):
    run, data, _ = ddp_run
    r0, r1 = _records(run, stage)
    cfg = load_config(run / "config.yaml")
    st = getattr(cfg.train, stage)
    assert (r0["world_size"], r1["world_size"]) == (2, 2)
    assert r0["step"] == r1["step"] == STEPS[stage]
    n = STEPS[stage] * st.batch_size
    assert len(r0["indices"]) == len(r1["indices"]) == n
    assert r0["indices"] != r1["indices"] and r0["indices_sha1"] != r1["indices_sha1"]
    # exactly the positions r::2 of the epoch-0 draw of the shared sampler
    ds = PreparedDataset(data, "train")
    mask = np.asarray(ds.annotated_mask(), bool)
    ratio = 1.0 if stage == "apn" else cfg.data.annotated_ratio
    if stage == "apn":
        assert mask[r0["indices"]].all() and mask[r1["indices"]].all()
    sampler = MixedCorpusSampler(
        mask,
        ratio,
        num_samples=max(int(mask.sum()) if stage == "apn" else len(ds), st.batch_size),
        seed=cfg.train.seed,
        world_size=2,
    )
    draw = sampler.epoch_indices(0)
    assert r0["indices"] == draw[0::2][:n].tolist()
    assert r1["indices"] == draw[1::2][:n].tolist()
    # DDP kept the trainable weights in sync
    assert r0["trainable_sha1"] == r1["trainable_sha1"]
    assert r0["per_module"] == r1["per_module"]


def test_only_rank_zero_writes_checkpoints_and_logs(ddp_run):
    run, _, proc = ddp_run
    for name in ("codec", "audio_codec", "apn", "generator", "critic"):
        assert (run / f"{name}.safetensors").is_file(), name
    meta = json.loads((run / "meta.json").read_text())
    assert meta["stages"]["generator"]["step"] == STEPS["generator"]
    assert {"codec.pt", "apn.pt", "generator.pt"} <= {p.name for p in (run / "state").iterdir()}
    assert not [p for p in run.rglob("*") if ".tmp" in p.name]
    # one TensorBoard event file per stage (rank 0 only), one CSV per stage
    assert len(list((run / "tb" / "codec").glob("events.out.tfevents.*"))) == 1
    assert len(list((run / "tb" / "generator").glob("events.out.tfevents.*"))) == 1
    assert (run / "logs" / "codec.csv").read_text().count("\n") > 1
    # the training CSV has one row per metric per logged step, not two (one writer)
    rows = (run / "logs" / "codec.csv").read_text().splitlines()[1:]
    keys = [tuple(r.split(",")[:3]) for r in rows]
    assert len(keys) == len(set(keys))
    assert "distributed training: 2 processes" in proc.stderr + proc.stdout
    # the critic (double backward through DDP) and the adversarial term ran on every step
    gen_csv = (run / "logs" / "generator.csv").read_text()
    assert "train/critic" in gen_csv and "train/adversarial" in gen_csv
