"""``report.md``: the report as Markdown tables for people."""

from __future__ import annotations


def _num(x: float | None, digits: int = 2) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def _p(x: float | None) -> str:
    if x is None:
        return "n/a"
    return "< 0.001" if x < 0.001 else f"{x:.3f}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out + [""]


def report_markdown(report: dict) -> str:
    """Render the report dict of :func:`~gesturegen.study.analysis.report.analyze_study`."""
    t = report["study_type"]
    lines = [f"# Study report ({t})", ""]
    lines += [
        f"Raters analysed: {report['n_raters']} of {report['n_raters_total']} "
        f"({len(report['excluded'])} excluded by the attention checks); "
        f"responses analysed: {report['n_responses']}.",
        "",
        f"Exclusion rule: {report['exclusion_rule']}.",
        "",
        f"## Ranking ({report['ranking_measure']})",
        "",
    ]
    lines += _table(
        ["rank", "condition", "estimate", "95 % interval"],
        [
            [
                str(i + 1),
                r["condition"],
                _num(r["strength"]),
                f"{_num(r['low'])} .. {_num(r['high'])}",
            ]
            for i, r in enumerate(report["ranking"])
        ],
    )
    section = report.get(t, {})
    if t == "pairwise":
        lines += [
            "## Bradley-Terry strengths",
            "",
            f"{section['model']}; {section['identification']}.",
            "",
        ]
        lines += _table(
            ["condition", "strength", "se", "Wald 95 %", "bootstrap 95 %", "win rate", "compared"],
            [
                [
                    c["condition"], _num(c["strength"]), _num(c["se"]),
                    f"{_num(c['low'])} .. {_num(c['high'])}",
                    f"{_num(c['bootstrap_low'])} .. {_num(c['bootstrap_high'])}",
                    _num(c["win_rate"]), _num(c["comparisons"], 1),
                ]
                for c in section["conditions"]
            ],
        )  # fmt: skip
    elif t == "rating":
        lines += ["## Human-likeness", "", f"Intervals: {section['intervals']}.", ""]
        lines += _table(
            ["condition", "n", "mean", "95 %", "median", "95 %"],
            [
                [
                    c["condition"], str(c["n"]), _num(c["mean"], 1),
                    f"{_num(c['low'], 1)} .. {_num(c['high'], 1)}", _num(c["median"], 1),
                    f"{_num(c['median_low'], 1)} .. {_num(c['median_high'], 1)}",
                ]
                for c in section["conditions"]
            ],
        )  # fmt: skip
    elif t == "match":
        lines += [
            "## Appropriateness",
            "",
            f"{section['measure']}. Intervals: {section['intervals']}.",
            "",
        ]
        lines += _table(
            ["condition", "n", "MAS", "95 %", "matched", "no pref.", "mismatched"],
            [
                [
                    c["condition"], str(c["n"]), _num(c["mas"]),
                    f"{_num(c['low'])} .. {_num(c['high'])}", _num(c["matched_share"]),
                    _num(c["tie_share"]), _num(c["mismatched_share"]),
                ]
                for c in section["conditions"]
            ],
        )  # fmt: skip
    control = report.get("control")
    if control:
        lines += ["## Control trials (label descriptions)", "", f"{control['measure']}.", ""]
        lines += _table(
            ["condition", "n", "accuracy", "95 %", "p (vs 1/2, Holm)"],
            [
                [
                    c["condition"], str(c["n"]), _num(c["accuracy"]),
                    f"{_num(c['low'])} .. {_num(c['high'])}", _p(test["p_adjusted"]),
                ]
                for c, test in zip(control["conditions"], control["test"]["conditions"])
            ],
        )  # fmt: skip
    tests = report["tests"]
    lines += ["## Tests", "", f"Primary: {tests['primary']['method']}.", ""]
    lines += _table(
        ["a", "b", "difference", "statistic", "p", "p (adjusted)", "significant"],
        [
            [
                c["a"], c["b"], _num(c["difference"]), _num(c["statistic"]), _p(c["p"]),
                _p(c["p_adjusted"]), "yes" if c["significant"] else "no",
            ]
            for c in tests["primary"]["comparisons"]
        ],
    )  # fmt: skip
    if "chance" in tests:
        lines += [f"Against chance: {tests['chance']['method']}.", ""]
        lines += _table(
            ["condition", "matched", "mismatched", "p (adjusted)"],
            [
                [c["condition"], str(c["successes"]), str(c["failures"]), _p(c["p_adjusted"])]
                for c in tests["chance"]["conditions"]
            ],
        )
    glmm = tests.get("glmm")
    if glmm and "coefficients" in glmm:
        lines += [f"GLMM: {glmm['model']}.", ""]
        if glmm.get("note"):
            lines += [f"Note: {glmm['note']}", ""]
        lines += _table(
            ["term", "estimate", "se", "95 %", "p"],
            [
                [c["name"], _num(c["estimate"], 3), _num(c["se"], 3),
                 f"{_num(c['low'], 3)} .. {_num(c['high'], 3)}", _p(c["p"])]
                for c in glmm["coefficients"]
            ],
        )  # fmt: skip
    elif glmm:
        lines += [f"GLMM: not fitted ({glmm.get('skipped', 'unknown reason')}).", ""]
    dunn = tests.get("dunn")
    if dunn and "comparisons" in dunn:
        kw = tests["kruskal"]
        lines += [
            f"Kruskal-Wallis on {dunn['data']}: H = {_num(kw['statistic'])}, df = {kw['df']}, "
            f"p = {_p(kw['p'])}. Dunn's post-hoc test ({dunn['adjust']}):",
            "",
        ]
        lines += _table(
            ["a", "b", "z", "p", "p (adjusted)"],
            [
                [c["a"], c["b"], _num(c["z"]), _p(c["p"]), _p(c["p_adjusted"])]
                for c in dunn["comparisons"]
            ],
        )
    if report.get("warnings"):
        lines += ["## Warnings", ""] + [f"- {w}" for w in report["warnings"]] + [""]
    return "\n".join(lines)
