"""The chunk joins of long-form generation, measured on the unblended generator output (M9).

The pipeline's join rule (:func:`gesturegen.pipeline.continue_chunk`) makes every join smooth
whatever the model does, so seam metrics on the final motion test the blending. Here the raw
generator output of every chunk (``GenerationResult.raw_chunks``) is tiled without blending
(:func:`unblended_sequence`) and scored with :mod:`gesturegen.metrics.joins`: the step speed
and jerk at the joins (and inside the chunks, for scale) and the rest reversion at chunk onsets
(``d_before / d_after`` of the mean distance to the dataset's mean pose over the ``K`` frames on
each side of a join; > 1: chunks start nearer the rest pose than the previous chunk ended).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gesturegen.metrics import join_kinematics, pooled_rest_reversion, rest_reversion_distances


def unblended_sequence(
    raw_chunks: np.ndarray, chunk_starts: Sequence[int], seed_frames: int, n_frames: int
) -> tuple[np.ndarray, list[int]]:
    """Tile the raw chunk outputs into one sequence, without any join blending.

    Chunk 0 gives all its ``M + N`` rows (frames ``s_0 ..``); every later chunk ``k`` gives its
    ``N`` generated rows ``M..M+N`` at frames ``s_k + M ..`` (its first ``M`` rows only
    reproduce its seed, frames the previous chunk already gave). The result is cut at
    ``n_frames``.

    Args:
        raw_chunks: ``(K, M + N, J, 3)`` generator output of every chunk (any space).
        chunk_starts: ``(K,)`` first output frame of every chunk (stride ``N``).
        seed_frames: M.
        n_frames: frames to keep.

    Returns:
        ``(sequence (T, J, 3), join frames)``: the join of chunk ``k >= 1`` is ``s_k + M``,
        listed when it lies in ``1..T-1``.

    Raises:
        ValueError: chunks that do not tile (a start other than the previous chunk's end - M).
    """
    raw = np.asarray(raw_chunks)
    if raw.ndim != 4 or len(raw) != len(chunk_starts) or len(raw) == 0:
        raise ValueError(f"raw chunks {raw.shape} do not match {len(chunk_starts)} starts")
    m = seed_frames
    pieces, joins = [raw[0]], []
    end = int(chunk_starts[0]) + raw.shape[1]
    for k in range(1, len(raw)):
        first = int(chunk_starts[k]) + m
        if first != end:
            raise ValueError(f"chunk {k} starts its new frames at {first}, not at {end}")
        joins.append(first)
        pieces.append(raw[k, m:])
        end = first + raw.shape[1] - m
    seq = np.concatenate(pieces)[:n_frames]
    return seq, [j for j in joins if 1 <= j <= len(seq) - 1]


@dataclass
class JoinAccumulator:
    """Join statistics of one motion source pooled over clips."""

    join_speed: list = field(default_factory=list)
    inside_speed: list = field(default_factory=list)
    join_jerk: list = field(default_factory=list)
    inside_jerk: list = field(default_factory=list)
    before: list = field(default_factory=list)
    after: list = field(default_factory=list)

    def add(
        self,
        positions: np.ndarray,
        joins: Sequence[int],
        fps: float,
        rest_pose: np.ndarray,
        frames: int,
    ) -> None:
        """Add one clip: ``positions (T, J, 3)`` with its join frames (skipped if T < 4)."""
        joins = [j for j in joins if 1 <= j <= len(positions) - 1]
        if len(positions) < 4 or not joins:
            return
        k = join_kinematics(positions, joins, fps)
        self.join_speed.append(k.join_speed)
        self.inside_speed.append(k.inside_speed)
        self.join_jerk.append(k.join_jerk)
        self.inside_jerk.append(k.inside_jerk)
        before, after = rest_reversion_distances(positions, joins, rest_pose, frames)
        self.before.append(before)
        self.after.append(after)

    def summary(self) -> dict | None:
        """``{velocity, velocity_inside, jerk, jerk_inside, rest_reversion, n_joins}`` (means
        over the pooled joins / inside steps; None entries where nothing was measured), or
        None without any join."""
        if not self.join_speed:
            return None

        def mean(parts: list) -> float | None:
            x = np.concatenate(parts)
            return float(x.mean()) if x.size else None

        rr = pooled_rest_reversion(np.concatenate(self.before), np.concatenate(self.after))
        return {
            "velocity": mean(self.join_speed),
            "velocity_inside": mean(self.inside_speed),
            "jerk": mean(self.join_jerk),
            "jerk_inside": mean(self.inside_jerk),
            "rest_reversion": float(rr) if np.isfinite(rr) else None,
            "n_joins": int(sum(len(x) for x in self.join_speed)),
        }
