"""Loudness normalisation of a waveform: its active-speech level is scaled to a target level.

The one level rule of the project: ``prepare`` (training windows), the inference pipeline and
everything that generates through it (evaluation, analysis) call :func:`normalize_loudness`
before audio features are computed and before waveform windows reach the audio codec, so a
voice recorded 12 dB quieter gives the same model inputs.

Level (BS.1770 / EBU R128 gating, without the K-weighting filter):

1. hops of :data:`HOP_S` (0.1 s); the power of a hop is the mean square of its samples after
   removing the hop's mean (a DC offset is no loudness);
2. blocks of :data:`BLOCK_HOPS` hops (0.4 s, 75 % overlap): block ``j`` is the mean power of
   hops ``j - 3 .. j`` (fewer at the start);
3. absolute gate: blocks above :data:`ABS_GATE_DB` (-70 dBFS) count;
4. relative gate: of those, blocks above their mean power minus :data:`REL_GATE_DB` (10 dB)
   count, which drops the pauses of speech;
5. the level is ``10 log10`` of the mean power of the counted blocks, in dB relative to a
   full-scale square wave (a full-scale sine is -3 dB). No counted block: no level.

Gain: ``target_db - level``, at most ``max_gain_db`` (noise-only or very quiet audio is not
blown up to speech level); no level (silence below the absolute gate): the audio is left as it
is, so silence stays silent. Loud audio is attenuated without limit. Scaling the input by a
constant changes nothing in the output as long as no block crosses the absolute gate and the
gain stays below its cap.

Modes (``data.loudness``):

* ``clip``: one gain for the whole waveform, from its level (offline: prepare, generate);
* ``window``: a gain with bounded look-back and one hop of look-ahead, for streaming. The
  gain of hop ``h`` comes from the blocks ending at hops ``h - W + 1 .. h`` (``W = window_s /
  HOP_S``; the blocks reach 0.3 s further back), so the output up to the end of a hop depends
  only on the input up to the end of that hop, and on nothing more than ``window_s + 0.3`` s
  before its start. A look-back without any block above the absolute gate gives gain 1 (the
  start of the audio, or a long silence); one with noise only gets the capped gain. Like a
  compressor, a falling gain applies at once to the whole hop (the hop that brings speech
  after noise is not blown up by the noise's gain) and a rising gain ramps linearly over the
  hop. Unlike step 4 above, its relative gate is taken against the mean of *every* block of
  the look-back, the absolute gate only deciding whether there is speech at all: over a short
  look-back a near-silent block on either side of the absolute gate moved the threshold by
  0.15 dB, enough to flip a block and make the gain depend on the input's scale (12 dB quieter
  speech: 2.7e-3 waveform difference); now the gain is exactly scale-free. On long speech it
  comes close to the ``clip`` gain once the first window has passed. Inference (the
  pipeline and streaming alike) uses this rule for runs prepared with ``clip``
  (``docs/streaming.md``);
* ``none``: the waveform unchanged (datasets and runs prepared before this rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gesturegen.config import DataConfig

HOP_S = 0.1  # seconds per hop (BS.1770: 400 ms blocks with 75 % overlap)
BLOCK_HOPS = 4  # hops per gating block (0.4 s)
ABS_GATE_DB = -70.0  # absolute gate (BS.1770 uses -70 LKFS)
REL_GATE_DB = 10.0  # relative gate below the mean of the absolutely gated blocks (BS.1770)
LOUDNESS_MODES = ("clip", "window", "none")
_ROWS_PER_PASS = 4096  # hops whose windowed gain is computed at once (bounds memory)


@dataclass(frozen=True)
class LoudnessSettings:
    """The loudness rule a dataset was prepared with (and the pipeline must repeat).

    Attributes:
        mode: ``clip``, ``window`` or ``none`` (see the module doc).
        target_db: the active level the audio is scaled to (dB re full scale).
        max_gain_db: the largest gain applied (dB).
        window_s: look-back of the ``window`` mode (seconds).
    """

    mode: str = "clip"
    target_db: float = -23.0
    max_gain_db: float = 30.0
    window_s: float = 10.0

    def __post_init__(self) -> None:
        if self.mode not in LOUDNESS_MODES:
            raise ValueError(f"loudness mode must be one of {LOUDNESS_MODES}, got {self.mode!r}")

    @classmethod
    def from_config(cls, cfg: DataConfig) -> LoudnessSettings:
        """The settings of ``data.loudness*``."""
        return cls(
            mode=cfg.loudness,
            target_db=cfg.loudness_target_db,
            max_gain_db=cfg.loudness_max_gain_db,
            window_s=cfg.loudness_window_s,
        )


def hop_samples(sr: int) -> int:
    """Samples per hop at ``sr`` (``round(HOP_S * sr)``, at least 1)."""
    return max(1, int(round(HOP_S * sr)))


def hop_powers(audio: np.ndarray, sr: int) -> np.ndarray:
    """Mean square ``(H,)`` float64 of every hop, each hop's mean removed (last hop partial)."""
    x = np.asarray(audio, np.float64).reshape(-1)
    hop = hop_samples(sr)
    n_hops = -(-len(x) // hop)
    padded = np.zeros(n_hops * hop)
    padded[: len(x)] = x
    rows = padded.reshape(n_hops, hop)
    counts = np.full(n_hops, float(hop))
    if n_hops and len(x) % hop:
        counts[-1] = len(x) % hop
    mean = rows.sum(axis=1) / np.maximum(counts, 1.0)
    square = (rows * rows).sum(axis=1) / np.maximum(counts, 1.0)
    return np.maximum(square - mean * mean, 0.0)


def block_powers(hops: np.ndarray) -> np.ndarray:
    """Mean power ``(H,)`` of the block ending at every hop (hops ``j - 3 .. j``, fewer first)."""
    n = len(hops)
    padded = np.concatenate([np.zeros(BLOCK_HOPS - 1), hops])
    total = sum(padded[k : k + n] for k in range(BLOCK_HOPS))  # local sums: no running error
    return total / np.minimum(np.arange(1, n + 1), BLOCK_HOPS)


def _gated_mean(blocks: np.ndarray) -> float | None:
    """Mean power of the blocks passing both gates (module doc), or None when none does."""
    loud = blocks[blocks > 10 ** (ABS_GATE_DB / 10)]
    if loud.size == 0:
        return None
    kept = loud[loud > loud.mean() * 10 ** (-REL_GATE_DB / 10)]
    return float(kept.mean() if kept.size else loud.mean())


def active_level_db(audio: np.ndarray, sr: int) -> float | None:
    """Gated active level of a waveform ``(S,)`` in dB re full scale; None below the gate."""
    power = _gated_mean(block_powers(hop_powers(audio, sr)))
    return None if power is None else 10 * math.log10(power)


def clip_gain_db(audio: np.ndarray, sr: int, settings: LoudnessSettings) -> float:
    """The ``clip`` mode's gain (dB): ``target - level``, capped; 0 without a level."""
    level = active_level_db(audio, sr)
    if level is None:
        return 0.0
    return min(settings.target_db - level, settings.max_gain_db)


def window_hop_gains(audio: np.ndarray, sr: int, settings: LoudnessSettings) -> np.ndarray:
    """The ``window`` mode's linear gain ``(H,)`` of every hop.

    Hop ``h``'s gain comes from the blocks ending at hops ``h - W + 1 .. h`` with ``W =
    round(window_s / HOP_S)``: their gated mean, as :func:`active_level_db` computes it for
    a whole clip, turned into a capped gain; 1 when none passes the absolute gate.
    """
    blocks = block_powers(hop_powers(audio, sr))
    n = len(blocks)
    w = max(1, int(round(settings.window_s / HOP_S)))
    # row h of the look-back: blocks h - w + 1 .. h (NaN before the start)
    padded = np.concatenate([np.full(w - 1, np.nan), blocks])
    gains = np.ones(n)
    for lo in range(0, n, _ROWS_PER_PASS):
        hi = min(n, lo + _ROWS_PER_PASS)
        look = np.lib.stride_tricks.sliding_window_view(padded[lo : hi + w - 1], w)  # (r, w)
        gains[lo:hi] = look_back_gains(look, settings)
    return gains


def look_back_gains(look: np.ndarray, settings: LoudnessSettings) -> np.ndarray:
    """The ``window`` mode's linear gain ``(R,)`` of hops whose look-backs are the rows of
    ``look`` ``(R, W)`` (block powers, NaN before the start of the audio).

    The relative gate is taken against the mean of every block of the row (module doc); the
    absolute gate only decides whether there is speech at all (else gain 1).
    """
    abs_gate = 10 ** (ABS_GATE_DB / 10)
    rel = 10 ** (-REL_GATE_DB / 10)
    with np.errstate(invalid="ignore", divide="ignore"):
        n_loud = np.sum(look > abs_gate, axis=1)  # speech present at all (NaN compares False)
        # the relative gate against every block of the look-back, so the gain is exactly
        # scale-free (a block near the absolute gate cannot move the threshold)
        mean1 = np.nansum(look, axis=1) / np.maximum(np.sum(~np.isnan(look), axis=1), 1)
        kept = np.where(look > (mean1 * rel)[:, None], look, np.nan)
        n_kept = np.sum(~np.isnan(kept), axis=1)
        mean2 = np.where(n_kept > 0, np.nansum(kept, axis=1) / np.maximum(n_kept, 1), mean1)
        level = 10 * np.log10(np.where(n_loud > 0, mean2, 1.0))
    gain_db = np.minimum(settings.target_db - level, settings.max_gain_db)
    return np.where(n_loud > 0, 10 ** (gain_db / 20), 1.0)


def window_gain(audio: np.ndarray, sr: int, settings: LoudnessSettings) -> np.ndarray:
    """The ``window`` mode's per-sample linear gain ``(S,)`` float64 (module doc).

    Hop ``h`` takes its gain ``g_h`` (:func:`window_hop_gains`) at once when it is below the
    previous hop's (``g_0`` at once), else ramps linearly from ``g_{h-1}`` to ``g_h`` over its
    samples.
    """
    x = np.asarray(audio).reshape(-1)
    hop = hop_samples(sr)
    gains = window_hop_gains(x, sr, settings)
    previous = np.minimum(np.concatenate([gains[:1], gains[:-1]]), gains)  # falls at once
    frac = (np.arange(hop) + 1) / hop  # (hop,): reaches the hop's gain at its last sample
    per_sample = previous[:, None] + (gains - previous)[:, None] * frac[None, :]
    return per_sample.reshape(-1)[: len(x)]


def normalize_loudness(audio: np.ndarray, sr: int, settings: LoudnessSettings) -> np.ndarray:
    """``audio (S,)`` scaled to the target active level (float32; see the module doc).

    Args:
        audio: mono waveform.
        sr: its sample rate.
        settings: the rule (:meth:`LoudnessSettings.from_config` of ``data``, or the run's
            record of it).

    Returns:
        ``(S,)`` float32: the same array values scaled by the ``clip`` gain, by the causal
        ``window`` gain, or unchanged for ``none``.
    """
    x = np.asarray(audio, np.float32).reshape(-1)
    if settings.mode == "none" or x.size == 0:
        return x
    if settings.mode == "clip":
        gain_db = clip_gain_db(x, sr, settings)
        return x if gain_db == 0.0 else (x * np.float32(10 ** (gain_db / 20))).astype(np.float32)
    return (x * window_gain(x, sr, settings)).astype(np.float32)
