"""How much does a corpus's ground-truth motion move, and when? The real-speech figures of a corpus.

For every clip of one or more corpus folders (``gesturegen synth`` output, ``import`` output, or
any folder of clip folders), prints the three figures of ``benchmarks/real_speech.py`` computed
on the clip's *own* motion and words (:func:`gesturegen.metrics.speech_following.
speech_following`): wrist speed while speaking over that in pauses, the slower arm's speed
over the faster arm's, and the mean wrist speed over real mocap's (0.0118 units per frame, a
BEAT2 take). Median and 10th-90th percentiles over clips.

For annotated clips it also splits the wrist motion by gesture phase (``phase_left`` /
``phase_right`` intervals of ``labels.tsv``; frames outside any phase are ``none``): the share
of hand-frames in each phase, the share of the wrist path travelled in it, and the mean speed.

A model trained on a corpus can hardly move more on a real voice than the corpus moves itself,
so these figures bound what ``benchmarks/real_speech.py`` can show for a model trained on it.

Usage::

    python benchmarks/corpus_motion.py CORPUS_DIR [CORPUS_DIR ...]
    python benchmarks/corpus_motion.py demo_out/corpus/saga demo_out/corpus/bige
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gesturegen.io.corpus_folder import ClipError, list_clips, read_clip
from gesturegen.metrics.speech_following import REAL_WRIST_SPEED, speech_following, wrist_speeds

FIGURES = ("speaking_over_pause", "slower_over_faster_arm", "speed_over_real")
HANDS = ("right", "left")  # the column order of wrist_speeds


def phase_rows(labels, n_frames: int, fps: float) -> dict[str, np.ndarray]:
    """``{hand: (T,) object array}`` of the phase class per frame (``"none"`` outside)."""
    rows = {h: np.full(n_frames, "none", dtype=object) for h in HANDS}
    for iv in labels:
        for h in HANDS:
            if iv.group == f"phase_{h}":
                a, b = int(round(iv.start * fps)), int(round(iv.end * fps))
                rows[h][max(a, 0) : min(b, n_frames)] = iv.value
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("corpora", nargs="+", type=Path, help="corpus folders (folders of clips)")
    args = p.parse_args(argv)
    per_clip: list[dict[str, float]] = []
    path_by_phase: dict[str, float] = {}
    frames_by_phase: dict[str, int] = {}
    for corpus in args.corpora:
        if not corpus.is_dir():
            print(f"{corpus}: no such corpus folder")
            return 2
        for cid in list_clips(corpus):
            try:
                clip = read_clip(corpus / cid)
            except ClipError as exc:
                print(f"{exc}")
                return 2
            fig = speech_following(clip.positions, clip.words, clip.fps)
            fig["speed_over_real"] = fig["mean_wrist_speed"] / REAL_WRIST_SPEED
            per_clip.append(fig)
            if clip.labels is None:
                continue
            speeds = wrist_speeds(clip.positions)
            rows = phase_rows(clip.labels, len(speeds), clip.fps)
            for k, hand in enumerate(HANDS):
                row = rows[hand]
                for phase in set(row):
                    mask = row == phase
                    path_by_phase[phase] = path_by_phase.get(phase, 0.0) + speeds[mask, k].sum()
                    frames_by_phase[phase] = frames_by_phase.get(phase, 0) + int(mask.sum())
    if not per_clip:
        print("no clips found")
        return 2
    print(f"{len(per_clip)} clips of {', '.join(str(c) for c in args.corpora)}")
    for name in FIGURES:
        v = np.array([c[name] for c in per_clip], np.float64)
        v = v[np.isfinite(v)]
        lo, hi = np.percentile(v, [10, 90])
        print(f"  {name:24s} median {np.median(v):.3f}  (p10 {lo:.3f}, p90 {hi:.3f})")
    if frames_by_phase:
        n, path = sum(frames_by_phase.values()), sum(path_by_phase.values())
        print("  by phase (annotated clips, both hands): share of frames / of wrist path / speed")
        for phase in sorted(frames_by_phase, key=lambda q: -frames_by_phase[q]):
            f = frames_by_phase[phase]
            print(
                f"    {phase:10s} {f / n:.3f} / {path_by_phase[phase] / path:.3f} / "
                f"{path_by_phase[phase] / f:.4f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
