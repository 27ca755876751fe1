"""Evaluation jobs: the test-set report, the ablation study and the feature-variance analysis.

* :mod:`gesturegen.evaluation.evaluate` -- ``gesturegen evaluate``: generate every clip of a
  split, compute FGD, Diversity, MAJE, beat consistency and control accuracy per corpus.
* :mod:`gesturegen.experiments.ablation` -- ``gesturegen ablate``: the paper's four variants.
* :mod:`gesturegen.evaluation.feature_analysis` -- ``gesturegen analyze-features``: L1 distance
  to the original-label baseline per altered label group, with a GEE test and a figure.
* :mod:`gesturegen.evaluation.report` -- Markdown/CSV tables of the above.

The metrics themselves are pure functions in :mod:`gesturegen.metrics`.
"""
