"""The numerical core, in the order the data flows through it.

:mod:`~cmcfit.fitting.motion` (the thumb's motion in the hand TCS, least-squares sums prepared
once) → :mod:`~cmcfit.fitting.conditioning` (static ends, checks) →
:mod:`~cmcfit.fitting.locate` (location least squares) → :mod:`~cmcfit.fitting.costs` (the costs in
plain numpy, the reference) and :mod:`~cmcfit.fitting.kernels` (the same costs compiled: the hot
loop) → :mod:`~cmcfit.fitting.search` (search over the two axis directions) →
:mod:`~cmcfit.fitting.refit` (each repetition searched or polished, cross-validation, the chosen
axes on all repetitions: the one pipeline of a fit, its bootstrap and its sensitivity) →
:mod:`~cmcfit.fitting.verdict` (is the answer trustworthy?) → :mod:`~cmcfit.fitting.fit` (the
typed result of a hand).
"""
