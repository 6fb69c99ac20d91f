"""The similarity transform between two layouts: turned about the vertical, scaled, moved.

``x_target = scale * Rz(yaw_rad) @ x_source + translation_m`` (world frames of
the two scenes, metres; ``Rz`` turns counter-clockwise seen from above, world
z is up). :func:`estimate_similarity` is the weighted least-squares estimate
from corresponding points: Umeyama's closed form restricted to rotations about
z. With centred points ``X`` (source) and ``Y`` (target) and weights ``w``,

* the yaw maximises ``sum_k w_k Y_k . Rz X_k``, so
  ``yaw = atan2(B, A)`` with ``A = sum w (X_x Y_x + X_y Y_y)`` and
  ``B = sum w (X_x Y_y - X_y Y_x)`` (the vertical parts do not depend on it);
* the scale is ``(hypot(A, B) + sum w X_z Y_z) / sum w |X|^2``;
* the translation carries the weighted source centroid onto the target's.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from knowledge.errors import ConfigurationError

logger = logging.getLogger(__name__)

#: Below this horizontal cross-covariance (m^2, weighted) the yaw is undetermined and taken as 0.
YAW_DEGENERACY = 1e-12
#: Smallest scale returned (a fit whose best scale is not positive is degenerate).
MIN_SCALE = 1e-9


def rotation_z(yaw_rad: float) -> np.ndarray:
    """The rotation about world z by ``yaw_rad`` (counter-clockwise from above), shape (3, 3)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap_angle(a: float) -> float:
    """``a`` (radians) wrapped into ``(-pi, pi]``."""
    w = math.remainder(float(a), 2 * math.pi)
    return math.pi if w == -math.pi else w


@dataclass(frozen=True)
class SimilarityTransform:
    """``x_target = scale * Rz(yaw_rad) @ x_source + translation_m``.

    Attributes
    ----------
    scale : float
        Uniform scale, > 0.
    yaw_rad : float
        Turn about world z, radians, wrapped into ``(-pi, pi]``.
    translation_m : ndarray, shape (3,)
        Metres, target world frame.
    """

    scale: float = 1.0
    yaw_rad: float = 0.0
    translation_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        t = np.asarray(self.translation_m, dtype=float).reshape(-1)
        if t.shape != (3,) or not np.isfinite(t).all():
            raise ConfigurationError(f"similarity transform: translation_m must be 3 finite numbers (m), "
                                     f"got {self.translation_m!r}")
        s = self.scale
        if isinstance(s, bool) or not isinstance(s, (int, float, np.floating)) \
                or not math.isfinite(s) or s <= 0:
            raise ConfigurationError(f"similarity transform: scale must be a number > 0, got {s!r}")
        y = self.yaw_rad
        if isinstance(y, bool) or not isinstance(y, (int, float, np.floating)) or not math.isfinite(y):
            raise ConfigurationError(f"similarity transform: yaw_rad must be a finite number, got {y!r}")
        object.__setattr__(self, "translation_m", t)
        object.__setattr__(self, "scale", float(s))
        object.__setattr__(self, "yaw_rad", wrap_angle(float(y)))

    @property
    def rotation(self) -> np.ndarray:
        """``Rz(yaw_rad)``, shape (3, 3)."""
        return rotation_z(self.yaw_rad)

    @property
    def yaw_deg(self) -> float:
        """The yaw in degrees."""
        return math.degrees(self.yaw_rad)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Carry points of the source frame into the target frame.

        Parameters
        ----------
        points : array_like, shape (n, 3) or (3,)
            Metres, source world frame.

        Returns
        -------
        ndarray, the shape of ``points``
            Metres, target world frame.
        """
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (3,) or p.ndim > 2:
            raise ConfigurationError(f"similarity transform: expected points of shape (n, 3) or (3,), "
                                     f"got {p.shape}")
        return self.scale * (p @ self.rotation.T) + self.translation_m

    def turn(self, vectors: np.ndarray) -> np.ndarray:
        """Turn directions (normals) with the layout, shape (n, 3) or (3,); no scale, no shift."""
        v = np.asarray(vectors, dtype=float)
        return v @ self.rotation.T

    def inverse(self) -> SimilarityTransform:
        """The transform from the target frame back to the source frame."""
        s = 1.0 / self.scale
        return SimilarityTransform(s, -self.yaw_rad, -s * (rotation_z(-self.yaw_rad) @ self.translation_m))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields: ``scale``, ``yaw_rad``, ``yaw_deg``, ``translation_m`` ([x, y, z], m)."""
        return {"scale": float(self.scale), "yaw_rad": float(self.yaw_rad),
                "yaw_deg": float(self.yaw_deg),
                "translation_m": [float(v) for v in self.translation_m]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SimilarityTransform:
        """Inverse of :meth:`to_dict` (``yaw_rad``, else ``yaw_deg``).

        Raises
        ------
        ConfigurationError
            A missing or malformed field.
        """
        try:
            yaw = float(d["yaw_rad"]) if "yaw_rad" in d else math.radians(float(d["yaw_deg"]))
            return cls(float(d["scale"]), yaw, np.asarray(d["translation_m"], dtype=float))
        except KeyError as exc:
            raise ConfigurationError(f"similarity transform record: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"similarity transform record: {exc}") from None


def _check_pairs(source_points, target_points, weights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.asarray(source_points, dtype=float)
    y = np.asarray(target_points, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or y.shape != x.shape:
        raise ConfigurationError(f"estimate_similarity: expected two arrays of shape (n, 3), "
                                 f"got {x.shape} and {y.shape}")
    if len(x) < 2:
        raise ConfigurationError(f"estimate_similarity: needs at least 2 point pairs, got {len(x)}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ConfigurationError("estimate_similarity: points must be finite")
    w = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    if w.shape != (len(x),) or not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
        raise ConfigurationError(f"estimate_similarity: weights must be {len(x)} finite numbers >= 0 "
                                 f"with a positive sum")
    return x, y, w


def estimate_similarity(source_points: np.ndarray, target_points: np.ndarray,
                        weights: np.ndarray | None = None) -> SimilarityTransform:
    """Weighted least-squares similarity transform about world z carrying source onto target.

    Minimises ``sum_k w_k |y_k - (s Rz(yaw) x_k + t)|^2`` over ``s > 0``,
    ``yaw`` and ``t`` (closed form, module docstring).

    Parameters
    ----------
    source_points, target_points : array_like, shape (n, 3)
        Corresponding points, metres, each in its scene's world frame; n >= 2.
    weights : array_like, shape (n,), optional
        Non-negative, positive sum (default: all 1).

    Returns
    -------
    SimilarityTransform
        With ``yaw_rad = 0`` when the points have no horizontal spread (the
        turn is then undetermined), and the scale floored at
        :data:`MIN_SCALE` when no positive scale fits.

    Raises
    ------
    ConfigurationError
        Malformed input, or all weighted source points at one place.
    """
    x, y, w = _check_pairs(source_points, target_points, weights)
    return fit_similarity(x, y, w)


def fit_similarity(x: np.ndarray, y: np.ndarray, w: np.ndarray, *, yaw_rad: float | None = None,
                   scale: float | None = None) -> SimilarityTransform:
    """The least-squares transform with the yaw and / or the scale held fixed where given.

    Unchecked core of :func:`estimate_similarity` (module docstring). With a
    fixed ``yaw_rad`` the scale is ``(A cos yaw + B sin yaw + C) / var``; with
    a fixed ``scale`` the yaw is the free one's (it does not depend on the
    scale); the translation is always the weighted centroids'.

    Parameters
    ----------
    x, y : ndarray, shape (n, 3)
        Source and target points, metres.
    w : ndarray, shape (n,)
        Non-negative weights with a positive sum.
    yaw_rad, scale : float, optional
        Held fixed when given.

    Returns
    -------
    SimilarityTransform

    Raises
    ------
    ConfigurationError
        The scale is free and the weighted source points all lie at one place.
    """
    w = np.asarray(w, dtype=float)
    w = w / w.sum()
    mx, my = w @ x, w @ y
    X, Y = x - mx, y - my
    a = float(w @ (X[:, 0] * Y[:, 0] + X[:, 1] * Y[:, 1]))
    b = float(w @ (X[:, 0] * Y[:, 1] - X[:, 1] * Y[:, 0]))
    c = float(w @ (X[:, 2] * Y[:, 2]))
    h = math.hypot(a, b)
    if yaw_rad is None:
        yaw = math.atan2(b, a) if h > YAW_DEGENERACY else 0.0
    else:
        yaw = float(yaw_rad)
    if scale is None:
        var = float(w @ (X * X).sum(axis=1))
        if var <= 0.0:
            raise ConfigurationError("estimate_similarity: the weighted source points all lie at one place")
        s = (a * math.cos(yaw) + b * math.sin(yaw) + c) / var
        if s < MIN_SCALE:
            logger.debug("estimate_similarity: best scale %.3g is not positive; floored", s)
            s = MIN_SCALE
    else:
        s = float(scale)
    t = my - s * (rotation_z(yaw) @ mx)
    return SimilarityTransform(s, yaw, t)
