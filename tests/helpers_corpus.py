"""Small corpora in the corpus folder format for data tests (no synthetic generator needed).

Motion is the template pose plus smooth random sway, audio is low noise with voiced sine
syllables, words are a few direction-giving words, and annotated corpora get label intervals
with valid schema values.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gesturegen.io.corpus_folder import write_clip, write_splits
from gesturegen.labels import load_schema
from gesturegen.records import Clip, LabelInterval, WordTiming
from gesturegen.skeleton import template_pose

WORDS = ("go", "left", "at", "the", "church", "then", "right", "tower", "behind", "fountain")


def smooth_motion(n_frames: int, fps: float, rng: np.random.Generator, amp: float = 0.03):
    """Template pose + low-pass random sway ``(T, 53, 3)`` float32."""
    base = template_pose()
    noise = rng.standard_normal((n_frames, *base.shape))
    k = max(1, int(fps * 0.3))  # ~0.3 s moving average, applied twice
    kernel = np.ones(k) / k
    for _ in range(2):
        noise = np.apply_along_axis(lambda v: np.convolve(v, kernel, mode="same"), 0, noise)
    t = np.arange(n_frames)[:, None, None] / fps
    sway = 0.01 * np.sin(2 * np.pi * 0.3 * t + rng.uniform(0, 6.28, base.shape))
    return (base + amp * noise / (noise.std() + 1e-9) + sway).astype(np.float32)


def speech_like_audio(seconds: float, sr: int, rng: np.random.Generator, f0: float = 150.0):
    """Noise floor plus voiced syllables (harmonic bursts with pauses), float32 in [-1, 1]."""
    n = int(round(seconds * sr))
    t = np.arange(n) / sr
    audio = 0.002 * rng.standard_normal(n)
    start = 0.1
    while start < seconds - 0.3:
        dur = rng.uniform(0.12, 0.25)
        m = (t >= start) & (t < start + dur)
        tt = t[m] - start
        env = np.sin(np.pi * tt / dur) ** 2
        pitch = f0 * rng.uniform(0.85, 1.2)
        audio[m] += 0.2 * env * sum(np.sin(2 * np.pi * h * pitch * tt) / h for h in (1, 2, 3))
        start += dur + rng.uniform(0.05, 0.3)
    return audio.astype(np.float32)


def make_words(seconds: float, rng: np.random.Generator) -> list[WordTiming]:
    words, t = [], 0.2
    while t < seconds - 0.4:
        d = rng.uniform(0.2, 0.35)
        words.append(WordTiming(round(t, 3), round(t + d, 3), str(rng.choice(WORDS))))
        t += d + rng.uniform(0.05, 0.2)
    return words


def make_labels(seconds: float, rng: np.random.Generator) -> list[LabelInterval]:
    """A few intervals in every categorical group with valid class names."""
    schema = load_schema()
    out = []
    for g in schema.categorical_groups:
        s = float(rng.uniform(0, seconds / 2))
        e = float(min(seconds, s + rng.uniform(0.5, 1.5)))
        cls = g.classes[int(rng.integers(len(g.classes)))]
        out.append(LabelInterval(g.name, round(s, 3), round(e, 3), cls.name))
    return out


def default_split(i: int) -> str:
    """Clip i of every 6: four train, one val, one test."""
    return ("train", "train", "train", "train", "val", "test")[i % 6]


def make_corpus(
    root: str | Path,
    name: str,
    *,
    n_clips: int = 6,
    seconds: float = 4.0,
    annotated: bool = True,
    seed: int = 0,
    fps: float = 30.0,
    sample_rate: int = 16000,
    speakers: tuple[str, ...] = ("spk_a", "spk_b"),
    split_of=default_split,
) -> Path:
    """Write ``n_clips`` clips and ``splits.json`` into ``root/name``; returns that folder."""
    corpus_dir = Path(root) / name
    rng = np.random.default_rng(seed)
    splits = {}
    for i in range(n_clips):
        clip_id = f"{name}_{i:03d}"
        n_frames = int(round(seconds * fps)) + 1
        clip = Clip(
            clip_id=clip_id,
            positions=smooth_motion(n_frames, fps, rng),
            fps=fps,
            audio=speech_like_audio(seconds, sample_rate, rng),
            sample_rate=sample_rate,
            words=make_words(seconds, rng),
            labels=make_labels(seconds, rng) if annotated else None,
            speaker=speakers[i % len(speakers)],
            corpus=name,
        )
        write_clip(corpus_dir, clip)
        splits[clip_id] = split_of(i)
    write_splits(corpus_dir, splits)
    return corpus_dir


def make_two_corpora(
    root: str | Path, seconds: float = 4.0, n_annotated: int = 6, n_unannotated: int = 12
) -> list[tuple[str, Path]]:
    """An annotated corpus (30 fps motion) and an unannotated one (25 fps, 22.05 kHz audio)."""
    a = make_corpus(root, "saga", n_clips=n_annotated, seconds=seconds, annotated=True, seed=1)
    b = make_corpus(
        root,
        "bige",
        n_clips=n_unannotated,
        seconds=seconds,
        annotated=False,
        seed=2,
        fps=25.0,
        sample_rate=22050,
        speakers=("ted_1", "ted_2", "ted_3"),
    )
    return [("saga", a), ("bige", b)]
