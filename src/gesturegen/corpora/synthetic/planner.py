"""Gesture planning for the synthetic corpus and the label intervals written from the plan.

The planner decides, for one utterance and speaker style, which words get which gesture:

1. entity and position mentions get representational gestures (with the speaker's gesture
   rate): the practice depends on the mention (indexing toward a spoken direction, drawing or
   shaping the outline of an entity, sizing big things, counting "three windows"...), the
   hand on the direction and the speaker's handedness, the stroke is aligned to the accented
   syllable; close mentions are chained into one gesture unit;
2. motion verbs, hedges and connectors may get action, hedging or discourse gestures where
   the hands are free;
3. other accented words get beats (quick downward flicks) where the hands are free;
4. long pauses may get a self-adaptor ("move").

With ``independent_forms`` = p > 0, the form of each gesture on a mention is, with
probability p, put together from other gestures (:func:`independent_form`): its practice
(with the phrase and position that go with it), hand shape, wrist distance and extent each
come from the natural form of another, randomly picked mention. Every group keeps its
distribution, but no longer depends on the gesture's word or on the gesture's other groups.
The motion renders every group, so a model trained on such a corpus must read each group to
get it right, and a request that sets one group against the others (a counterfactual edit) is
in distribution.

:func:`plan_labels` turns the plan into label intervals (phases, phrase, practice, hand
shape, wrist distance, extent, gesture position per hand, plus the spoken entity and position
of every mention); the motion is rendered from exactly these intervals.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gesturegen.corpora.synthetic.grammar import (
    CONNECTOR,
    ENTITY,
    HEDGE,
    POSITION,
    VERB,
    SpokenItem,
    Utterance,
    gloss_to_name,
)
from gesturegen.corpora.synthetic.paths import StrokeForm
from gesturegen.corpora.synthetic.style import SpeakerStyle
from gesturegen.labels import load_schema
from gesturegen.records import LabelInterval

LEFT, RIGHT = "left", "right"
BOTH = (LEFT, RIGHT)
MARGIN_S = 0.05  # minimum free time between two gesture units
MIN_CHAIN_PREP_S = 0.22  # shortest preparation between two chained strokes
# probability of a gesture per item kind: times the speaker's gesture rate, except hedges
_GESTURE_RATE = {ENTITY: 1.0, POSITION: 1.0, VERB: 0.35, HEDGE: 0.5, CONNECTOR: 0.2}

# practice weights per entity gloss
ENTITY_PRACTICES: dict[str, dict[str, float]] = {
    "horseshoe": {"drawing": 3, "shaping": 2},
    "floor": {"shaping": 3, "sizing": 1},
    "stairs": {"drawing": 2, "shaping": 2},
    "window": {"drawing": 2, "shaping": 1, "sizing": 1},
    "church": {"shaping": 2, "drawing": 2},
    "door": {"drawing": 2, "shaping": 1},
    "sculpture": {"modelling": 2, "shaping-modelling": 2, "grasping": 1},
    "lamp": {"grasping": 2, "drawing": 1},
    "tower": {"drawing": 2, "shaping": 2, "sizing": 1},
    "bowl": {"shaping-modelling": 2, "shaping": 2, "grasping": 1},
    "street": {"drawing": 3, "shaping": 1},
    "town hall": {"shaping-sizing": 2, "sizing": 2, "shaping": 1},
    "square": {"shaping-sizing": 1, "sizing": 2, "drawing": 1},
    "building": {"shaping": 2, "sizing": 2},
    "artwork": {"modelling": 2, "drawing": 2},
    "roof": {"shaping": 3, "drawing": 1},
    "fountain": {"drawing": 2, "modelling": 1, "shaping-modelling": 1},
    "hedge": {"shaping": 3, "drawing": 1},
}
_POINTING = {"indexing": 6, "grasping-indexing": 1}
POSITION_PRACTICES: dict[str, dict[str, float]] = {
    "inside": {"indexing": 2, "modelling-indexing": 2},
    "around": {"drawing": 3, "indexing": 1},
    "between": {"sizing": 2, "modelling-indexing": 1, "shaping-sizing": 1},
    "together": {"modelling": 2, "grasping": 1},
}
HAND_SHAPES: dict[str, dict[str, float]] = {
    "indexing": {"G": 6, "G_loose": 2.5, "G_bent": 1, "D": 0.5},
    "grasping-indexing": {"C_small": 1, "O": 1},
    "drawing": {"G": 4, "G_loose": 2, "D": 1, "H_loose": 1},
    "shaping": {
        "B": 2,
        "B_spread": 1,
        "B_loose": 2,
        "C": 1.5,
        "C_large": 1,
        "C_loose": 1,
        "C_large_loose": 0.5,
        "5_bent": 0.5,
    },
    "sizing": {"B": 2, "B_loose": 1.5, "C_large": 1, "5": 0.5},
    "grasping": {"O": 1.5, "C_small": 1.5, "C": 1, "5_bent": 0.5},
    "modelling": {"C": 2, "C_large": 1, "5_bent": 1, "C_loose": 1},
    "shaping-modelling": {"C": 2, "C_large": 1, "5_bent": 1},
    "modelling-indexing": {"G": 1, "C_small": 1},
    "shaping-sizing": {"B": 2, "B_spread": 1},
    "counting": {"H_loose": 1, "5": 1, "5_loose": 1, "G": 0.5},
    "action": {"B_loose": 1, "5_loose": 1, "B": 1},
    "hedging": {"5": 1, "5_loose": 1, "B_spread": 1, "B_loose_spread": 1},
    "beat": {"B_loose": 2, "5_loose": 2, "B_loose_spread": 1, "C_loose": 1},
    "discourse": {"5_loose": 1, "B_loose_spread": 1, "B_spread": 1},
    "move": {"5_loose": 1, "C_loose": 1},
}
ZONES: dict[str, dict[str, float]] = {
    "pointing": {"D-EK": 3, "D-O": 3, "D-C": 1},
    "beat": {"D-C": 3, "D-CE": 2, "D-KO": 1, "0": 1},
    "iconic": {"D-C": 2, "D-EK": 3, "D-CE": 1, "D-O": 1},
    "discourse": {"D-C": 2, "D-EK": 1},
    "move": {"D-KO": 1},
}
_ZONE_RANK = {"D-KO": -2, "D-CE": -1, "D-C": 0, "0": 0, "D-EK": 1, "D-O": 2}
# share of beats made with both hands (times the speaker's two_handed); speakers beat with both
# hands often, and a corpus of one-handed beats trains a model that keeps the other arm still
BEAT_TWO_HANDED = 0.4
TWO_HANDED_PROB = {
    "sizing": 0.85,
    "shaping-sizing": 0.85,
    "modelling": 0.85,
    "shaping-modelling": 0.85,
    "shaping": 0.5,
    "hedging": 0.3,
    "discourse": 0.4,
}
STROKE_S = {
    "indexing": (0.25, 0.4),
    "grasping-indexing": (0.3, 0.45),
    "drawing": (0.5, 0.8),
    "shaping": (0.45, 0.7),
    "sizing": (0.3, 0.45),
    "grasping": (0.3, 0.45),
    "modelling": (0.45, 0.7),
    "shaping-modelling": (0.5, 0.7),
    "shaping-sizing": (0.4, 0.6),
    "modelling-indexing": (0.4, 0.6),
    "action": (0.45, 0.7),
    "hedging": (0.45, 0.7),
    "beat": (0.1, 0.16),
    "discourse": (0.3, 0.45),
    "move": (0.6, 0.9),
    "counting": (0.5, 0.85),
}


@dataclass
class PlannedStroke:
    """One stroke: preparation start, optional pre-stroke hold start, stroke span, hold end."""

    prep_start: float
    start: float
    end: float
    hold_end: float
    form: StrokeForm
    pre_start: float | None = None
    hands: tuple[str, ...] = BOTH


@dataclass
class PlannedUnit:
    """A gesture unit: strokes between leaving and returning to rest.

    ``hands`` are the hands of the first stroke; later strokes use all or one of them, a hand
    that sits out a stroke holds still until it joins again or the unit retracts.
    """

    hands: tuple[str, ...]
    strokes: list[PlannedStroke] = field(default_factory=list)
    retr_s: float = 0.45
    kind: str = "representational"  # "representational" | "beat" | "other"

    @property
    def start(self) -> float:
        """Start of the first preparation (s)."""
        return self.strokes[0].prep_start

    @property
    def end(self) -> float:
        """End of the retraction (s), possibly past the clip end."""
        return self.strokes[-1].hold_end + self.retr_s


def _weighted(rng: np.random.Generator, table: dict[str, float]) -> str:
    names = list(table)
    w = np.asarray([table[k] for k in names], np.float64)
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def _hand_shape(practice: str, style: SpeakerStyle, rng: np.random.Generator) -> str:
    table = {
        k: v * ((0.5 + 2.0 * style.looseness) if "loose" in k else 1.0)
        for k, v in HAND_SHAPES[practice].items()
    }
    return _weighted(rng, table)


def _zone(kind: str, style: SpeakerStyle, rng: np.random.Generator) -> str:
    table = {k: v * float(np.exp(style.reach * _ZONE_RANK[k])) for k, v in ZONES[kind].items()}
    return _weighted(rng, table)


def _extent(kind: str, size: str, style: SpeakerStyle, rng: np.random.Generator) -> str:
    if kind == "move":
        table = {"0": 3.0, "SMALL": 1.0}
    elif kind == "beat":
        table = {"SMALL": 3.0, "0": 1.0, "MEDIUM": 0.5}
    else:
        table = {"SMALL": 1.0, "MEDIUM": 2.0, "LARGE": 1.0}
        if size == "large":
            table["LARGE"] *= 4.0
        elif size == "small":
            table["SMALL"] *= 4.0
    a3 = style.amplitude**3
    if "LARGE" in table:
        table["LARGE"] *= a3
    table["SMALL"] /= a3
    return _weighted(rng, table)


def independent_form(
    form: StrokeForm, utterance: Utterance, style: SpeakerStyle, rng: np.random.Generator
) -> tuple[StrokeForm, tuple[str, ...]]:
    """``form`` of a mention with its groups taken from other, independent gestures
    (``utterance`` holds that mention, so it has at least one to draw from).

    Four donors are drawn, each the natural form (:func:`_mention_form`) of a mention picked
    at random from the utterance: the first gives the practice with the phrase and gesture
    position that go with it (a pointing practice is deictic and points where its donor's
    word said), the others the hand shape, the wrist distance and the extent, one each. So
    every group keeps the distribution it has in the corpus, but the groups of one gesture
    no longer depend on its word or on each other. The entity (what a shaping traces) stays
    the word's; the hands are chosen again for the new practice and position.
    """
    mentions = [it for it in utterance.items if it.kind in (ENTITY, POSITION)]  # never empty

    def donor() -> StrokeForm:
        other = mentions[int(rng.integers(len(mentions)))]
        return _mention_form(other, utterance, style, rng)[0]

    kind, shape, zone, size = donor(), donor(), donor(), donor()
    new = StrokeForm(
        practice=kind.practice,
        phrase=kind.phrase,
        hand_shape=shape.hand_shape,
        wrist_distance=zone.wrist_distance,
        extent=size.extent,
        position=kind.position,
        entity=form.entity,
        count=kind.count,
    )
    return new, _choose_hands(new.practice, new.position, style, rng)


def _dominant(style: SpeakerStyle, rng: np.random.Generator) -> str:
    return RIGHT if rng.random() < style.right_handed else LEFT


def _choose_hands(practice: str, position: str, style: SpeakerStyle, rng) -> tuple[str, ...]:
    p_both = min(0.95, TWO_HANDED_PROB.get(practice, 0.08) * style.two_handed)
    if position in ("between", "together"):
        p_both = 0.9
    if rng.random() < p_both:
        return BOTH
    if position in ("left", "right") and rng.random() < 0.8:
        return (LEFT,) if position == "left" else (RIGHT,)
    return (_dominant(style, rng),)


def _mention_form(
    item: SpokenItem, utterance: Utterance, style: SpeakerStyle, rng: np.random.Generator
) -> tuple[StrokeForm, tuple[str, ...]]:
    """Form and hands of a representational gesture for an entity or position mention."""
    if item.kind == POSITION:
        table = POSITION_PRACTICES.get(item.gloss, _POINTING)
        practice = _weighted(rng, table)
        position, entity = item.gloss, ""
        deictic = practice in ("indexing", "grasping-indexing")
        phrase = "deictic" if deictic else "iconic-deictic"
    else:
        table = dict(ENTITY_PRACTICES[item.gloss])
        if item.count:
            table["counting"] = 2.0 * sum(table.values())
        if item.size == "large":
            table["sizing"] = table.get("sizing", 0.0) + 2.0
        practice = _weighted(rng, table)
        entity, position, phrase = item.gloss, "", "iconic"
        # an entity in a phrase with a relative position may be placed there (iconic-deictic)
        near = [it for it in utterance.items if it.kind == POSITION and it.phrase == item.phrase]
        if near and practice != "counting" and rng.random() < 0.3:
            position, phrase = near[0].gloss, "iconic-deictic"
        if practice not in ("counting",) and rng.random() < 0.1:
            phrase += "-beat"  # iconic-beat / iconic-deictic-beat: beat rebounds in the stroke
    kind = "pointing" if practice in ("indexing", "grasping-indexing") else "iconic"
    form = StrokeForm(
        practice=practice,
        phrase=phrase,
        hand_shape=_hand_shape(practice, style, rng),
        wrist_distance=_zone(kind, style, rng),
        extent=_extent(kind, item.size, style, rng),
        position=position,
        entity=entity,
        count=item.count or 2,
    )
    return form, _choose_hands(practice, position, style, rng)


def _item_form(
    item: SpokenItem, utterance: Utterance, style: SpeakerStyle, rng: np.random.Generator
) -> tuple[StrokeForm, tuple[str, ...]]:
    """Form and hands of the gesture on a mention, motion verb, hedge or connector."""
    if item.kind in (ENTITY, POSITION):
        return _mention_form(item, utterance, style, rng)
    # motion verb: action (the hand walks the route); hedge: hedging; connector: discourse
    practice, phrase, kind = {
        VERB: ("action", "iconic", "iconic"),
        HEDGE: ("hedging", "discourse", "discourse"),
        CONNECTOR: ("0", "discourse", "discourse"),
    }[item.kind]
    table = "discourse" if practice == "0" else practice
    form = StrokeForm(
        practice=practice,
        phrase=phrase,
        hand_shape=_hand_shape(table, style, rng),
        wrist_distance=_zone(kind, style, rng),
        extent=_extent(kind, "", style, rng),
    )
    return form, _choose_hands(table, "", style, rng)


def _timing(
    accent: float, practice: str, style: SpeakerStyle, rng: np.random.Generator
) -> PlannedStroke:
    lo, hi = STROKE_S[practice]
    tempo = float(np.sqrt(style.speaking_rate / 5.0))
    dur = float(rng.uniform(lo, hi)) / tempo
    if practice == "beat":
        start = accent - 0.6 * dur
        prep = float(rng.uniform(0.18, 0.28))
    else:
        start = accent - min(float(rng.uniform(0.08, 0.22)), 0.6 * dur)
        prep = float(rng.uniform(0.3, 0.5))
    stroke = PlannedStroke(start - prep, start, start + dur, start + dur, StrokeForm())
    if practice != "beat" and rng.random() < 0.1:  # pre-stroke hold
        pre = float(rng.uniform(0.12, 0.25))
        stroke.pre_start = start - pre
        stroke.prep_start = stroke.pre_start - prep
    if practice not in ("beat", "move") and rng.random() < style.hold_prob:
        stroke.hold_end = stroke.end + float(rng.uniform(0.15, 0.6))
    return stroke


def _free(units: list[PlannedUnit], a: float, b: float) -> bool:
    return all(b + MARGIN_S <= u.start or a >= u.end + MARGIN_S for u in units)


def plan_gestures(
    utterance: Utterance,
    style: SpeakerStyle,
    rng: np.random.Generator,
    independent_forms: float = 0.0,
) -> list[PlannedUnit]:
    """Plan the gesture units of one utterance (sorted by time, never overlapping).

    ``independent_forms``: the probability that a gesture's form is redrawn by
    :func:`independent_form` (0 draws nothing extra: the plan is the same as without it).
    """
    duration = utterance.duration
    limit = duration - 0.1
    units: list[PlannedUnit] = []
    used: set[int] = set()  # item indices that got a gesture
    current: PlannedUnit | None = None
    # 1. gestures on mentions, motion verbs, hedges and connectors, chained when close
    for idx, item in enumerate(utterance.items):
        if item.accent is None or item.kind not in _GESTURE_RATE:
            continue
        rate = _GESTURE_RATE[item.kind]
        if rng.random() >= (style.gesture_rate * rate if item.kind != HEDGE else rate):
            continue
        form, hands = _item_form(item, utterance, style, rng)
        mention = item.kind in (ENTITY, POSITION)
        if mention and independent_forms > 0.0 and rng.random() < independent_forms:
            form, hands = independent_form(form, utterance, style, rng)
        st = _timing(
            item.accent, form.practice if form.practice != "0" else form.phrase, style, rng
        )
        st.form = form
        retr = float(rng.uniform(0.4, 0.7))
        if st.prep_start < 0.05 or st.hold_end > limit:
            continue
        if current is None or st.prep_start >= current.end + MARGIN_S:
            st.hands = hands
            current = PlannedUnit(hands=hands, strokes=[st], retr_s=retr)
            units.append(current)
        else:
            last = current.strokes[-1]
            lead = st.pre_start if st.pre_start is not None else st.start
            prep_start = max(st.prep_start, last.end + 0.02)
            if lead - prep_start < MIN_CHAIN_PREP_S:
                continue  # no time to prepare: the word goes without a gesture
            # the hands already up keep gesturing: one of them alone, or all of them
            st.hands = hands if set(hands) <= set(current.hands) else current.hands
            last.hold_end = prep_start
            st.prep_start = prep_start
            current.strokes.append(st)
            current.retr_s = retr
        used.add(idx)
    # 2. beats on the remaining accents
    for idx, item in enumerate(utterance.items):
        if idx in used or item.accent is None or rng.random() >= style.beat_rate:
            continue
        st = _timing(item.accent, "beat", style, rng)
        st.form = StrokeForm(
            practice="0",
            phrase="beat",
            hand_shape=_hand_shape("beat", style, rng),
            wrist_distance=_zone("beat", style, rng),
            extent=_extent("beat", "", style, rng),
        )
        st.hands = (
            BOTH if rng.random() < BEAT_TWO_HANDED * style.two_handed else (_dominant(style, rng),)
        )
        unit = PlannedUnit(st.hands, [st], float(rng.uniform(0.25, 0.4)), "beat")
        if st.prep_start < 0.05 or unit.end > limit:
            continue
        if _free(units, unit.start, unit.end):
            units.append(unit)
            units.sort(key=lambda u: u.start)
            continue
        before = [u for u in units if u.start < st.start]
        if before and before[-1].kind == "beat":  # chain onto the previous beat
            prev = before[-1]
            last = prev.strokes[-1]
            rest = [u for u in units if u is not prev]
            new_end = st.hold_end + prev.retr_s
            if st.prep_start >= last.end + 0.02 and _free(rest, last.end, new_end):
                st.hands = prev.hands
                last.hold_end = st.prep_start
                prev.strokes.append(st)
    # 3. self-adaptors in long free stretches
    edges = [0.0] + [x for u in units for x in (u.start, u.end)] + [duration]
    for a, b in zip(edges[0::2], edges[1::2]):
        if b - a < 1.8 or rng.random() >= style.adaptor_rate:
            continue
        mid = 0.5 * (a + b)
        st = _timing(mid, "move", style, rng)
        st.form = StrokeForm(
            practice="0",
            phrase="move",
            hand_shape=_hand_shape("move", style, rng),
            wrist_distance="D-KO",
            extent=_extent("move", "", style, rng),
        )
        st.hands = (RIGHT if _dominant(style, rng) == LEFT else LEFT,)
        unit = PlannedUnit(st.hands, [st], float(rng.uniform(0.4, 0.6)), "other")
        if st.prep_start >= a + MARGIN_S and unit.end <= min(b - MARGIN_S, limit):
            units.append(unit)
    units.sort(key=lambda u: u.start)
    return units


def gesture_labels(units: list[PlannedUnit], duration: float) -> list[LabelInterval]:
    """Label intervals of planned units for every hand that moves.

    Per stroke and hand: ``phase`` prep / pre.hold / stroke / post.hold, ``phrase`` from the
    preparation to the end of the hold, and the form groups (practice, hand shape, wrist
    distance, extent, gesture position) over stroke plus hold; ``retr`` from the last hold to
    the end of the unit. A hand that sits out a stroke of its unit holds meanwhile.
    """
    out: list[LabelInterval] = []
    for unit in units:
        unit_hold_end = unit.strokes[-1].hold_end
        for hand in unit.hands:
            own = [st for st in unit.strokes if hand in st.hands]
            for k, st in enumerate(own):
                f = st.form
                hold_end = own[k + 1].prep_start if k + 1 < len(own) else unit_hold_end
                lead = st.pre_start if st.pre_start is not None else st.start
                out.append(LabelInterval(f"phase_{hand}", st.prep_start, lead, "prep"))
                if st.pre_start is not None:
                    out.append(LabelInterval(f"phase_{hand}", st.pre_start, st.start, "pre.hold"))
                out.append(LabelInterval(f"phase_{hand}", st.start, st.end, "stroke"))
                if hold_end > st.end + 1e-3:
                    out.append(LabelInterval(f"phase_{hand}", st.end, hold_end, "post.hold"))
                out.append(LabelInterval(f"phrase_{hand}", st.prep_start, hold_end, f.phrase))
                for group, value in (
                    ("practice", f.practice),
                    ("hand_shape", f.hand_shape),
                    ("wrist_distance", f.wrist_distance),
                    ("extent", f.extent),
                ):
                    out.append(LabelInterval(f"{group}_{hand}", st.start, hold_end, value))
                if f.position:
                    out.append(
                        LabelInterval(
                            f"gesture_position_{hand}",
                            st.start,
                            hold_end,
                            gloss_to_name(POSITION, f.position),
                        )
                    )
            retr_end = min(unit.end, duration)
            if retr_end > unit_hold_end + 1e-3:
                out.append(LabelInterval(f"phase_{hand}", unit_hold_end, retr_end, "retr"))
    return out


def speech_labels(utterance: Utterance) -> list[LabelInterval]:
    """``spoken_entity`` / ``spoken_position`` over the word span of every mention."""
    out = []
    for it in utterance.mentions():
        group = "spoken_entity" if it.kind == ENTITY else "spoken_position"
        out.append(LabelInterval(group, it.start, it.end, gloss_to_name(it.kind, it.gloss)))
    return out


def plan_labels(
    utterance: Utterance,
    style: SpeakerStyle,
    rng: np.random.Generator,
    independent_forms: float = 0.0,
) -> list[LabelInterval]:
    """All label intervals of one clip (sorted by start, then group), exact ground truth.

    ``independent_forms``: see :func:`plan_gestures`."""
    units = plan_gestures(utterance, style, rng, independent_forms)
    labels = speech_labels(utterance) + gesture_labels(units, utterance.duration)
    order = {name: k for k, name in enumerate(load_schema().names)}
    labels.sort(key=lambda iv: (round(iv.start, 6), order[iv.group], iv.end))
    return labels


def add_label_noise(
    intervals: list[LabelInterval], prob: float, duration: float, rng: np.random.Generator
) -> list[LabelInterval]:
    """Annotation noise: with probability ``prob`` per interval, either replace its value by
    another class of its group or move its start and end by up to 0.3 s each (kept inside
    ``[0, duration]``, at least 20 ms long). Motion is not changed."""
    if prob <= 0.0:
        return list(intervals)
    schema = load_schema()
    out = []
    for iv in intervals:
        if rng.random() >= prob:
            out.append(iv)
            continue
        if rng.random() < 0.5:
            names = [c.name for c in schema.group(iv.group).classes if c.name != iv.value]
            out.append(
                LabelInterval(iv.group, iv.start, iv.end, names[int(rng.integers(len(names)))])
            )
        else:
            s, e = sorted(
                float(x)
                for x in (iv.start + rng.uniform(-0.3, 0.3), iv.end + rng.uniform(-0.3, 0.3))
            )
            s = min(max(s, 0.0), max(duration - 0.02, 0.0))
            e = min(max(e, s + 0.02), duration)
            out.append(LabelInterval(iv.group, s, e, iv.value))
    return out
