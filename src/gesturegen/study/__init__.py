"""The human-evaluation kit: study design, stimuli, the rater server, simulation and analysis.

One study is one folder (:mod:`gesturegen.study.layout`, the contract every part shares):

* :mod:`~gesturegen.study.design`: the balanced, randomised design (pure);
* :mod:`~gesturegen.study.stimuli` and :mod:`~gesturegen.study.make`: ``study make``, one
  video per stimulus and the folder written atomically;
* :mod:`~gesturegen.study.server` (FastAPI, the ``studio`` extra) and ``static/``: ``study
  serve``, the page raters open;
* :mod:`~gesturegen.study.simulate` and :mod:`~gesturegen.study.power`: simulated raters for
  tests and planning;
* :mod:`~gesturegen.study.analysis`: ``study analyze``, the report.

Nothing is imported here, so ``import gesturegen.study.layout`` stays light (no FastAPI, no
rendering).
"""
