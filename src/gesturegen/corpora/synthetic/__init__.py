"""The embedded synthetic corpus: direction-giving speech, gestures and exact labels.

``synthesize_corpora(OUT)`` writes an annotated SaGA-like corpus (``OUT/saga``) and an
unannotated BiGe-like one (``OUT/bige``) in the corpus folder format. Lower-level pieces:
``synthesize_clip`` (one clip), ``motion_from_labels`` (render motion for given label
intervals, e.g. to make test data with a known gesture), ``generate_utterance`` (words and
syllables), ``synthesize_speech`` (audio) and ``speaker_style`` (speaker styles).
``synthesize_corpora(OUT, voice="tts")`` has the transcripts spoken by a neural voice (extra
``tts``; :mod:`~gesturegen.corpora.synthetic.tts`, :mod:`~gesturegen.corpora.synthetic.spoken`)
and times the words and gestures by it.
"""

from gesturegen.corpora.synthetic.corpus import (
    ANNOTATED_CORPUS,
    SOURCE_FPS,
    UNANNOTATED_CORPUS,
    ClipSpec,
    assign_splits,
    corpus_speakers,
    plan_corpus,
    synthesize_clip,
    synthesize_corpora,
    synthesize_corpus,
)
from gesturegen.corpora.synthetic.grammar import Utterance, count_syllables, generate_utterance
from gesturegen.corpora.synthetic.hands import hand_shape_params
from gesturegen.corpora.synthetic.motion import frame_count, motion_from_labels, parse_gestures
from gesturegen.corpora.synthetic.planner import add_label_noise, plan_gestures, plan_labels
from gesturegen.corpora.synthetic.speech import synthesize_speech
from gesturegen.corpora.synthetic.style import SpeakerStyle, default_style, speaker_style

__all__ = [
    "ANNOTATED_CORPUS",
    "SOURCE_FPS",
    "UNANNOTATED_CORPUS",
    "ClipSpec",
    "SpeakerStyle",
    "Utterance",
    "add_label_noise",
    "assign_splits",
    "corpus_speakers",
    "count_syllables",
    "default_style",
    "frame_count",
    "generate_utterance",
    "hand_shape_params",
    "motion_from_labels",
    "parse_gestures",
    "plan_corpus",
    "plan_gestures",
    "plan_labels",
    "speaker_style",
    "synthesize_clip",
    "synthesize_corpora",
    "synthesize_corpus",
    "synthesize_speech",
]
