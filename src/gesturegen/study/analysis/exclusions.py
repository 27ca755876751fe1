"""Which raters to exclude: attention checks failed (the rule is :func:`exclude_raters`)."""

from __future__ import annotations

from dataclasses import dataclass

from gesturegen.study.layout import Response, StudyKey

RULE = (
    "a rater is excluded when they failed more than {max_failed} of the attention checks they "
    "answered (a check expecting a side fails on an answer of the other side or 0; a check "
    "expecting at most N fails on a rating above N); raters who answered no check are kept"
)


@dataclass(frozen=True)
class RaterCheck:
    """Attention checks of one rater.

    Attributes:
        rater_id: the rater.
        source: ``human`` or ``simulated``.
        answered: responses stored (all trials).
        checks: attention checks answered.
        failed: attention checks failed.
        excluded: whether the rule excludes the rater.
    """

    rater_id: str
    source: str
    answered: int
    checks: int
    failed: int
    excluded: bool


def check_passed(expect: dict, value: float) -> bool:
    """Whether ``value`` meets a check's expectation (``{"sign": -1|1}`` or ``{"max": N}``;
    an expectation with both keys needs both; an empty one always passes)."""
    ok = True
    if "sign" in expect:
        ok = ok and value * float(expect["sign"]) > 0
    if "max" in expect:
        ok = ok and value <= float(expect["max"])
    if "min" in expect:
        ok = ok and value >= float(expect["min"])
    return ok


def rater_checks(key: StudyKey, responses: list[Response]) -> list[RaterCheck]:
    """Count answered and failed attention checks per rater, in order of first response."""
    stats: dict[str, list] = {}
    for r in responses:
        s = stats.setdefault(r.rater_id, [r.source, 0, 0, 0])
        s[1] += 1
        expect = key.checks.get(r.trial_id)
        if expect is not None:
            s[2] += 1
            s[3] += 0 if check_passed(expect, r.value) else 1
    return [RaterCheck(rid, s[0], s[1], s[2], s[3], False) for rid, s in stats.items()]


def exclude_raters(
    key: StudyKey, responses: list[Response], *, max_failed: int = 0
) -> list[RaterCheck]:
    """Apply the exclusion rule (see :data:`RULE`) to every rater with responses.

    Args:
        key: the study key (its ``checks``).
        responses: every stored response.
        max_failed: failed checks a rater may have and still be kept (0: any failure excludes).

    Returns:
        One :class:`RaterCheck` per rater, ``excluded`` set by the rule.
    """
    return [
        RaterCheck(c.rater_id, c.source, c.answered, c.checks, c.failed, c.failed > max_failed)
        for c in rater_checks(key, responses)
    ]
