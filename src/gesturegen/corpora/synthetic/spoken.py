"""Clips spoken by the neural voice: the voice times the words, then the clip audio is mixed.

With ``voice="tts"`` the grammar still writes the sentences (templates, entities, accents,
pauses between phrases, the rule that a sentence must fit the clip; some sentence pauses are
long, :data:`LONG_PAUSE_PROB`, as in real talk), but every
phrase is spoken by :class:`~gesturegen.corpora.synthetic.tts.NeuralVoice` and its words,
syllables and accents take the times the voice gave them. The accented syllable of a word is
the one espeak-ng marks with primary stress (secondary, then the grammar's choice, when it
marks none). The planner and the motion are then built on these times, so strokes land on
the stressed vowels of real speech. Phrases are mixed into one clip-length track, normalised
to the corpus peak, set to the speaker's level (``SpeakerStyle.gain_db``, plus up to 1.5 dB
per phrase) over a low noise floor, and rounded to the 16-bit grid like the built-in speech.
"""

from __future__ import annotations

import numpy as np

from gesturegen.corpora.synthetic.grammar import (
    UNSTRESSED,
    Slot,
    Syllable,
    TimedSentence,
    Utterance,
    accent_level,
    compose_utterance,
    count_syllables,
    phrase_pause,
    sentence_pause,
    stress_syllable,
)
from gesturegen.corpora.synthetic.speech import NOISE_FLOOR, PEAK, SAMPLE_RATE
from gesturegen.corpora.synthetic.style import SpeakerStyle
from gesturegen.corpora.synthetic.tts import NeuralVoice, VoicedWord, VoiceSettings, voice_settings

LENGTH_JITTER = 0.04  # log-normal spread of the speaking rate from phrase to phrase
# Real talk has long silences; the grammar's sentence pauses (0.45-0.9 s) leave no stretch
# 0.5 s away from every word, so a model never sees the hands rest while nobody speaks. A
# spoken clip makes this share of its sentence pauses long.
LONG_PAUSE_PROB = 0.3
LONG_PAUSE_S = (1.2, 2.5)
GAIN_JITTER_DB = 1.5
# A sentence whose grammar estimate ends this far past the clip is not spoken at all (it
# could not fit); the voice is about as fast as the grammar's timing at the same rate.
ESTIMATE_MARGIN = 0.8


def speaker_voice(style: SpeakerStyle, tempo: float = 1.0) -> VoiceSettings:
    """The voice settings of a synthetic speaker in a recording of the given tempo."""
    return voice_settings(
        style.speaking_rate * tempo, style.f0_hz, style.voice_noise, style.timing_noise, 0.0
    )


class _VoiceTimer:
    """A :data:`~gesturegen.corpora.synthetic.grammar.SentenceTimer` that speaks."""

    def __init__(
        self,
        voice: NeuralVoice,
        settings: VoiceSettings,
        rng: np.random.Generator,
        rate: float,
        limit: float,
        sample_rate: int,
    ) -> None:
        self.voice, self.settings, self.rng = voice, settings, rng
        self.rate, self.limit, self.sample_rate = rate, limit, sample_rate

    def __call__(
        self, phrases: list[list[Slot]], t0: float, phrase0: int, rng: np.random.Generator
    ) -> TimedSentence:
        n_syllables = sum(count_syllables(w) for p in phrases for s in p for w in s.words)
        estimate = t0 + ESTIMATE_MARGIN * (n_syllables / self.rate + 0.3 * (len(phrases) - 1))
        if estimate > self.limit:
            return TimedSentence([], [], estimate)  # it cannot fit: no need to speak it
        slots, spans, audio = [], [], []
        t = t0
        for k, phrase in enumerate(phrases):
            words = [w for slot in phrase for w in slot.words]
            scale = float(np.exp(self.rng.normal(0.0, LENGTH_JITTER)))
            gain = 10.0 ** (float(self.rng.uniform(-GAIN_JITTER_DB, GAIN_JITTER_DB)) / 20.0)
            settings = VoiceSettings(
                self.settings.length_scale * scale,
                self.settings.noise_scale,
                self.settings.noise_w,
                self.settings.pitch_factor,
            )
            final = "." if k == len(phrases) - 1 else ","
            spoken = self.voice.speak(words, settings, self.rng, final, self.sample_rate)
            offset = t - spoken.words[0].start
            voiced = iter(spoken.words)
            for slot in phrase:
                timed_words = []
                for wi, word in enumerate(slot.words):
                    sylls = _syllables(next(voiced), slot, wi, offset, phrase0 + k)
                    timed_words.append((word, sylls))
                slots.append((slot, timed_words))
            audio.append((offset, spoken.audio * np.float32(gain)))
            end = offset + spoken.words[-1].end
            spans.append((t, end))
            t = end
            if k < len(phrases) - 1:
                t += phrase_pause(rng)
        return TimedSentence(slots, spans, t, audio)


def spoken_sentence_pause(rng: np.random.Generator) -> float:
    """A pause between two spoken sentences: 0.45-0.9 s, or with probability
    :data:`LONG_PAUSE_PROB` a long one of 1.2-2.5 s."""
    if rng.random() < LONG_PAUSE_PROB:
        return float(rng.uniform(*LONG_PAUSE_S))
    return sentence_pause(rng)


def _syllables(
    word: VoicedWord, slot: Slot, word_index: int, offset: float, phrase: int
) -> list[Syllable]:
    """The grammar's syllables of a spoken word, at the voice's times plus ``offset``."""
    voiced = word.syllables()
    stress = [s.stress for s in voiced]
    if 2 in stress:
        at = stress.index(2)
    elif 1 in stress:
        at = stress.index(1)
    else:
        at = stress_syllable(word.text, len(voiced))
    level = accent_level(slot, word_index)
    return [
        Syllable(
            offset + s.start,
            offset + s.end,
            s.vowel,
            s.onset,
            level if k == at else UNSTRESSED,
            phrase,
        )
        for k, s in enumerate(voiced)
    ]


def mix_speech(
    sentences: list[TimedSentence],
    duration: float,
    gain_db: float,
    rng: np.random.Generator,
    sample_rate: int = SAMPLE_RATE,
) -> np.ndarray:
    """Mix the sentences' audio pieces into one track ``(round(duration * sample_rate),)``.

    The speech peaks at ``0.8 * 10 ** (gain_db / 20)`` over a noise floor of 0.003; the
    result is rounded to the 16-bit grid (written as PCM_16 exactly).
    """
    n = int(round(duration * sample_rate))
    out = np.zeros(n)
    for sentence in sentences:
        for start, piece in sentence.audio:
            i = int(round(start * sample_rate))
            a, b = max(i, 0), min(i + len(piece), n)
            if b > a:
                out[a:b] += piece[a - i : b - i]
    peak = float(np.abs(out).max())
    if peak > 0.0:
        out *= PEAK * 10.0 ** (gain_db / 20.0) / peak
    out += NOISE_FLOOR * rng.standard_normal(n)
    out = np.clip(out, -1.0, 1.0)
    return (np.round(out * 32767.0) / 32767.0).astype(np.float32)


def speak_utterance(
    duration: float,
    style: SpeakerStyle,
    tempo: float,
    words_rng: np.random.Generator,
    audio_rng: np.random.Generator,
    voice: NeuralVoice,
    topic: tuple[str, ...] | None = None,
    sample_rate: int = SAMPLE_RATE,
) -> tuple[Utterance, np.ndarray]:
    """A monologue of ``duration`` seconds spoken by the neural voice.

    Args:
        duration: clip length (s).
        style: the speaker (rate, pitch, voice variation, level).
        tempo: the recording's tempo factor on the speaking rate.
        words_rng: draws the sentences and pauses (as for the built-in speech).
        audio_rng: draws the voice's noise, the phrase jitter and the noise floor.
        voice: the loaded voice (:func:`~gesturegen.corpora.synthetic.tts.load_voice`).
        topic: landmarks the recording talks about most.
        sample_rate: Hz of the returned audio.

    Returns:
        ``(utterance at the voice's times, audio (round(duration * sample_rate),) float32)``.
    """
    rate = style.speaking_rate * tempo
    timer = _VoiceTimer(
        voice, speaker_voice(style, tempo), audio_rng, rate, duration - 0.2, sample_rate
    )
    utterance, sentences = compose_utterance(
        duration, words_rng, timer, topic, spoken_sentence_pause
    )
    audio = mix_speech(sentences, duration, style.gain_db, audio_rng, sample_rate)
    return utterance, audio
