"""Rotation classification (paper Section II-C-1b): codebook plus two discrete HMMs.

:class:`~knowledge.rotation.classifier.RotationClassifier` clusters rotation
feature windows into a codebook (k-means), trains one HMM on actions with and one
on actions without rotation, and decides by the larger log-likelihood (paper
Eq. 1). Packaged models are plain JSON in ``knowledge/data/``.
"""

from knowledge.rotation.classifier import RotationClassifier

__all__ = ["RotationClassifier"]
