"""Analysis of a study's responses: exclusions, Bradley-Terry, ratings, appropriateness, GLMM,
Dunn, bootstrap, report (see docs/study_analysis.md)."""

from gesturegen.study.analysis.report import analyze_responses, analyze_study

__all__ = ["analyze_responses", "analyze_study"]
