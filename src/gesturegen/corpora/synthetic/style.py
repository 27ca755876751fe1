"""Speaker styles of the synthetic corpus: how one speaker talks and gestures.

A style is drawn once per speaker index from the run seed, so ``spk03`` is the same person in
the annotated and in the unannotated corpus of one run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

_STYLE_STREAM = 7919  # fixed entropy word that separates style draws from clip draws


@dataclass(frozen=True)
class SpeakerStyle:
    """How one synthetic speaker talks and moves.

    Attributes:
        speaker: speaker id as written to ``meta.json`` (``"spk01"``).
        speaking_rate: syllables per second.
        f0_hz: mean voice pitch in Hz.
        formant_scale: vocal tract scale (formant frequencies multiply by it).
        gesture_rate: probability that an entity or position mention gets a gesture.
        beat_rate: probability that another accented word gets a beat.
        amplitude: scale of every gesture path (1 = neutral).
        right_handed: probability of the right hand for a one-handed gesture with no
            directional reason to pick a hand.
        two_handed: multiplier on the probability of a two-handed gesture.
        hold_prob: probability of a post-stroke hold after a representational stroke.
        reach: preference for far wrist zones (-1 close to the body ... 1 far out).
        looseness: preference for the loose hand-shape variants (0..1).
        adaptor_rate: probability of a self-adaptor movement in a long pause.
        sway: idle torso sway amplitude in radians.
        breathing_hz: breathing rate in Hz.
        head: head-nod amplitude in radians.
        rest_offset: offset of the resting wrists ``(3,)`` from the template pose.
        voice_noise: variation of the neural voice's sound (its ``noise_scale``; text-to-speech
            only, see :mod:`gesturegen.corpora.synthetic.tts`).
        timing_noise: variation of the neural voice's phoneme durations (its ``noise_w``).
        gain_db: recording level of the speaker's speech in dB relative to the corpus peak.
    """

    speaker: str
    speaking_rate: float = 5.0
    f0_hz: float = 140.0
    formant_scale: float = 1.0
    gesture_rate: float = 0.6
    beat_rate: float = 0.5
    amplitude: float = 1.0
    right_handed: float = 0.7
    two_handed: float = 1.0
    hold_prob: float = 0.5
    reach: float = 0.0
    looseness: float = 0.3
    adaptor_rate: float = 0.3
    sway: float = 0.02
    breathing_hz: float = 0.25
    head: float = 0.05
    rest_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    voice_noise: float = 0.667
    timing_noise: float = 0.8
    gain_db: float = 0.0

    def to_json(self) -> dict:
        """The style as a plain JSON-serialisable dict (floats rounded to 4 digits)."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, float):
                out[k] = round(v, 4)
        out["rest_offset"] = [round(float(v), 4) for v in self.rest_offset]
        return out


def speaker_id(index: int) -> str:
    """The meta.json speaker id of 1-based speaker ``index`` (``1`` -> ``"spk01"``)."""
    return f"spk{index:02d}"


def default_style(speaker: str = "spk00") -> SpeakerStyle:
    """A neutral, right-handed style (useful for hand-made test data)."""
    return SpeakerStyle(speaker=speaker)


def speaker_style(index: int, seed: int = 0) -> SpeakerStyle:
    """Draw the style of 1-based speaker ``index`` for run ``seed`` (deterministic).

    Speakers differ in speaking rate, pitch, gesture and beat rate, amplitude, handedness
    (roughly one in four prefers the left hand), reach, idle behaviour and (for the neural
    voice) voice variation and recording level.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, _STYLE_STREAM, index]))
    low_voice = rng.random() < 0.5
    f0 = rng.uniform(95.0, 140.0) if low_voice else rng.uniform(170.0, 240.0)
    left_handed = rng.random() < 0.25
    # real speakers use both arms nearly alike over a take (a BEAT2 take: slower arm 0.94 of
    # the faster); a mild preference keeps the corpus's unknown speaker from freezing one arm
    right = rng.uniform(0.3, 0.45) if left_handed else rng.uniform(0.55, 0.7)
    return SpeakerStyle(
        speaker=speaker_id(index),
        speaking_rate=float(rng.uniform(4.2, 6.0)),
        f0_hz=float(f0),
        formant_scale=float(1.0 if low_voice else rng.uniform(1.1, 1.2)),
        gesture_rate=float(rng.uniform(0.5, 0.9)),
        beat_rate=float(rng.uniform(0.55, 0.95)),
        amplitude=float(rng.uniform(0.95, 1.4)),
        right_handed=float(right),
        two_handed=float(rng.uniform(1.0, 1.6)),
        hold_prob=float(rng.uniform(0.3, 0.7)),
        reach=float(rng.uniform(-0.8, 0.8)),
        looseness=float(rng.uniform(0.0, 0.7)),
        adaptor_rate=float(rng.uniform(0.1, 0.5)),
        sway=float(rng.uniform(0.01, 0.035)),
        breathing_hz=float(rng.uniform(0.2, 0.32)),
        head=float(rng.uniform(0.03, 0.08)),
        rest_offset=tuple(float(v) for v in rng.uniform(-0.008, 0.008, 3)),
        # drawn last, so the traits above keep the values they had before voices had these
        voice_noise=float(rng.uniform(0.45, 0.8)),
        timing_noise=float(rng.uniform(0.5, 1.0)),
        gain_db=float(rng.uniform(-9.0, 0.0)),
    )
