"""Rotation vs no-rotation classification of an action with two discrete HMMs.

Paper, Section II-C-1-b and III-A: the windowed angle features of an action
(see :mod:`knowledge.features.orientation`) are quantised into the symbols of a
64-entry codebook built with K-means from all training windows (fixed initial
centres in [0, 1]^d); a window's symbol is the majority label of its k = 3
nearest training windows. Two discrete HMMs of 10 states, one trained on the
symbol sequences of actions *with* rotation and one on those *without*, are
trained by maximum likelihood (Baum-Welch); an action is classified by the
larger log-likelihood (Eq. 1)::

    lambda* = argmax [log P(o | lambda_noR), log P(o | lambda_r)]

Training uses scikit-learn (KMeans) and hmmlearn (CategoricalHMM), imported in
:meth:`RotationClassifier.fit`; the estimator contract comes from
:class:`knowledge.estimator.Estimator`, so loading a model and classifying
import neither. Inference is plain numpy (brute-force k-NN and a scaled forward algorithm on both models at
once), because the per-call overhead of those libraries alone exceeds the
budget of a single classification. A batch is classified at once: the k-NN
first searches the distinct training windows and keeps the answers it can
prove equal to the brute force (:meth:`RotationClassifier._certified_symbols`),
and sequences of similar length share one tree of matrix products.
"""

from __future__ import annotations

import importlib.resources
import json
import logging
import math
import os
import re
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from knowledge.errors import ConfigurationError, TrajectoryError, not_fitted
from knowledge.estimator import ClassifierMixin, Estimator

_log = logging.getLogger(__name__)

#: ``format`` field of the JSON model files.
FORMAT = "knowledge.rotation_classifier"
#: ``version`` field of the JSON model files written by this module.
FORMAT_VERSION = 1
#: Training windows are rounded to this many decimals (features are O(1)), so a
#: model read back from JSON predicts exactly like the one that was saved.
WINDOW_DECIMALS = 6
#: Start and transition probabilities are mixed with this much of a uniform
#: distribution after training, so no transition is impossible.
TRANSITION_FLOOR = 1e-6
#: Smallest accepted ``emission_floor``: keeps every emission probability
#: >= floor / K, so no symbol is impossible and the forward pass stays far from underflow.
MIN_EMISSION_FLOOR = 1e-12
#: A forward renormalisation total below this triggers the every-level recomputation.
_TINY_TOTAL = 1e-150
#: Up to this many neighbours are found by repeated argmin, beyond by argpartition.
_ARGMIN_MAX_K = 8
#: Unit roundoff of float32: an n-term float32 dot product is off by at most
#: ``gamma_n = n u / (1 - n u)`` times the sum of its terms' magnitudes.
_FLOAT32_UNIT_ROUNDOFF = 2.0 ** -24
#: Log-likelihoods of single-symbol sequences kept per model (by symbol and length).
_UNIFORM_CACHE_SIZE = 4096
#: JSON keys of the two models.
_MODEL_KEYS = {False: "no_rotation", True: "rotation"}
_PARAM_NAMES = ("startprob", "transmat", "emissionprob")


def _first_primes(n: int) -> list[int]:
    primes: list[int] = []
    candidate = 2
    while len(primes) < n:
        if all(candidate % p for p in primes if p * p <= candidate):
            primes.append(candidate)
        candidate += 1
    return primes


def halton_points(n: int, d: int) -> np.ndarray:
    """The first ``n`` points of the unscrambled Halton sequence in [0, 1)^d, origin skipped.

    Point ``i`` (1-based, so the origin is skipped) has as coordinate ``j`` the
    radical inverse of ``i`` in the ``j``-th prime base. Deterministic and
    evenly spread: the fixed initial K-means centres the paper asks for.

    This is ``scipy.stats.qmc.Halton(d, scramble=False).random(n + 1)[1:]``:
    scipy's sequence starts at index 0, the origin (a centre in the corner of
    the feature cube), which this one skips -- it is offset by one point. It
    is written out here because :mod:`knowledge` does not depend on scipy
    (``tests/test_rotation.py`` holds it against scipy's).

    Parameters
    ----------
    n : int
        Number of points.
    d : int
        Dimension.

    Returns
    -------
    ndarray, shape (n, d)
    """
    out = np.zeros((n, d))
    for j, base in enumerate(_first_primes(d)):
        i = np.arange(1, n + 1)
        f = 1.0
        while i.any():
            f /= base
            out[:, j] += f * (i % base)
            i //= base
    return out


def _as_sequences(sequences, d: int | None, where: str) -> list[np.ndarray]:
    """Validate a list of feature sequences, each shape (W_i, d), W_i >= 1, finite."""
    if isinstance(sequences, np.ndarray) and sequences.ndim == 2:
        raise TrajectoryError(
            f"{where}: expected a list of feature sequences (each of shape (W, d)), got one 2-D "
            f"array of shape {sequences.shape}; wrap a single sequence in a list"
        )
    out = []
    for i, s in enumerate(sequences):
        a = np.asarray(s, dtype=float)
        if a.ndim != 2 or a.shape[0] == 0 or (d is not None and a.shape[1] != d):
            want = "(W, d)" if d is None else f"(W, {d})"
            raise TrajectoryError(f"{where}: sequence {i}: expected shape {want} with W >= 1, got {a.shape}")
        d = a.shape[1]
        out.append(a)
    if out and not np.isfinite(out[0] if len(out) == 1 else np.concatenate(out)).all():
        for i, a in enumerate(out):
            if not np.isfinite(a).all():
                row = int(np.argwhere(~np.isfinite(a).all(axis=1))[0, 0])
                raise TrajectoryError(f"{where}: sequence {i}: non-finite feature at window {row}")
    return out


def _smooth(p: np.ndarray, floor: float) -> np.ndarray:
    """Rows of ``p`` as distributions mixed with ``floor`` of a uniform one.

    All-zero (or non-finite) rows, states EM never visited, become uniform.
    """
    p = np.where(np.isfinite(p), np.clip(p, 0.0, None), 0.0)
    s = p.sum(axis=-1, keepdims=True)
    p = np.where(s > 0, p / np.where(s > 0, s, 1.0), 1.0 / p.shape[-1])
    p = (1.0 - floor) * p + floor / p.shape[-1]
    return p / p.sum(axis=-1, keepdims=True)


class RotationClassifier(ClassifierMixin, Estimator):
    """Two discrete HMMs deciding whether an action contains a rotation (tilt).

    Parameters
    ----------
    n_symbols : int
        Codebook size, the number of K-means clusters (paper: 64). Reduced to
        the number of distinct training windows when there are fewer.
    n_neighbors : int
        k of the k-NN symbol assignment (paper: 3).
    n_states : int
        Hidden states of each HMM (paper: 10).
    n_restarts : int
        Baum-Welch runs per model from different random starts; the run with
        the largest training log-likelihood is kept.
    n_iter : int
        Most EM iterations per run.
    tol : float
        EM stops when the log-likelihood gains less than this (nats).
    emission_floor : float
        After training each state's emission distribution is mixed with this
        share of a uniform one, so an unseen symbol never has probability 0
        (at least ``MIN_EMISSION_FLOOR``).
    random_state : int or None
        Seed of the EM restarts (K-means is deterministic by construction).

    Attributes
    ----------
    codebook_ : ndarray, shape (K, d)
        K-means centres (the codebook), ``K = n_symbols_``.
    n_symbols_ : int
        Codebook size actually used.
    train_windows_ : ndarray, shape (N, d)
        All training windows (rounded to ``WINDOW_DECIMALS`` decimals).
    train_symbols_ : ndarray of int, shape (N,)
        Their K-means cluster, the labels the k-NN votes over.
    models_ : dict
        ``{False: {...}, True: {...}}`` (no rotation, rotation), each with
        ``startprob`` (S,), ``transmat`` (S, S) and ``emissionprob`` (S, K).
    log_likelihood_ : dict
        ``{False: float, True: float}`` training log-likelihood of each model.
    classes_ : ndarray of bool, ``[False, True]``
    n_features_in_ : int
        Feature columns ``d``.

    Notes
    -----
    Inference computes k-NN distances in float32 (exact for the stored
    windows; neighbours closer than float32 resolution may be ordered
    differently than in float64). State indices carry no meaning.
    """

    def __init__(self, n_symbols: int = 64, n_neighbors: int = 3, n_states: int = 10,
                 n_restarts: int = 3, n_iter: int = 100, tol: float = 1e-3,
                 emission_floor: float = 1e-3, random_state: int | None = 0,
                 resolution: float = 0.0):
        self.n_symbols = n_symbols
        self.n_neighbors = n_neighbors
        self.n_states = n_states
        self.n_restarts = n_restarts
        self.n_iter = n_iter
        self.tol = tol
        self.emission_floor = emission_floor
        self.random_state = random_state
        self.resolution = resolution

    # ------------------------------------------------------------------ checks
    def _check_params(self) -> None:
        for name in ("n_symbols", "n_neighbors", "n_states", "n_restarts", "n_iter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigurationError(f"{name}: expected a positive integer, got {value!r}")
        if not (isinstance(self.tol, (int, float)) and math.isfinite(self.tol) and self.tol >= 0):
            raise ConfigurationError(f"tol: expected a non-negative number, got {self.tol!r}")
        f = self.emission_floor
        if not (isinstance(f, (int, float)) and MIN_EMISSION_FLOOR <= f < 1):
            raise ConfigurationError(
                f"emission_floor: expected a number in [{MIN_EMISSION_FLOOR:g}, 1), got {f!r}")
        rs = self.random_state
        if rs is not None and (isinstance(rs, bool) or not isinstance(rs, (int, np.integer)) or rs < 0):
            raise ConfigurationError(f"random_state: expected a non-negative integer or None, got {rs!r}")
        r = self.resolution
        if isinstance(r, bool) or not (isinstance(r, (int, float)) and math.isfinite(r) and r >= 0):
            raise ConfigurationError(f"resolution: expected a non-negative number, got {r!r}")

    def _check_fitted(self) -> None:
        if not hasattr(self, "models_"):
            raise not_fitted("RotationClassifier is not fitted; call fit() or load a model first")

    # --------------------------------------------------------------- training
    def fit(self, sequences: Sequence[np.ndarray], y) -> RotationClassifier:
        """Build the codebook and train both HMMs.

        Parameters
        ----------
        sequences : sequence of ndarray, shape (W_i, d)
            Feature sequences of the training actions (one row per window).
        y : array_like of bool, shape (n,)
            True where the action contains a rotation.

        Returns
        -------
        self

        Raises
        ------
        ConfigurationError
            Bad hyper-parameters, ``y`` of the wrong length, or a class without
            training sequences.
        TrajectoryError
            Malformed feature sequences.
        """
        self._check_params()
        seqs = _as_sequences(sequences, None, "RotationClassifier.fit")
        y = np.asarray(y)
        if y.shape != (len(seqs),):
            raise ConfigurationError(
                f"RotationClassifier.fit: expected y of shape ({len(seqs)},), one label per sequence, "
                f"got {y.shape}")
        if y.dtype != bool:
            if not np.isin(y, [0, 1]).all():
                raise ConfigurationError(
                    f"RotationClassifier.fit: expected boolean labels y, got values {np.unique(y)[:5]}")
            y = y.astype(bool)
        for label in (False, True):
            if not (y == label).any():
                raise ConfigurationError(
                    f"RotationClassifier.fit: no training sequence labelled rotation={label}; "
                    f"both classes need at least one")

        lengths = np.array([len(s) for s in seqs])
        windows = np.round(np.concatenate(seqs, axis=0), WINDOW_DECIMALS)
        d = windows.shape[1]
        cluster_input = windows
        if self.resolution > 0:
            # Cluster the distinct window shapes at the given resolution, not every
            # window: otherwise K-means spends its symbols on sensor noise around
            # the pose that most windows share.
            cluster_input = np.unique(np.round(windows / self.resolution) * self.resolution, axis=0)
        n_distinct = len(np.unique(cluster_input, axis=0))
        k = min(int(self.n_symbols), n_distinct)
        if k < self.n_symbols:
            _log.info("rotation codebook: %d distinct training windows, using %d symbols instead of %d",
                      n_distinct, k, self.n_symbols)
        centres, labels = self._kmeans(cluster_input, k)
        if cluster_input is not windows:
            d2 = ((windows[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
            labels = np.argmin(d2, axis=1)

        self.n_features_in_ = d
        self.n_symbols_ = k
        self.codebook_ = centres
        self.train_windows_ = windows
        self.train_symbols_ = labels.astype(np.intp)
        self.classes_ = np.array([False, True])
        self._prepare()

        bounds = np.concatenate([[0], np.cumsum(lengths)])
        seeds = np.random.default_rng(self.random_state).integers(0, 2**31 - 1, size=(2, self.n_restarts))
        self.models_ = {}
        self.log_likelihood_ = {}
        for row, label in enumerate((False, True)):
            idx = np.flatnonzero(y == label)
            symbols = np.concatenate([labels[bounds[i]:bounds[i + 1]] for i in idx])
            params, ll = self._train_hmm(symbols, lengths[idx], k, seeds[row])
            self.models_[label] = params
            self.log_likelihood_[label] = ll
            _log.debug("rotation HMM %s: %d sequences, %d windows, log-likelihood %.3f",
                       _MODEL_KEYS[label], len(idx), len(symbols), ll)
        self._stack_models()
        return self

    def _kmeans(self, windows: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        from sklearn.cluster import KMeans

        init = halton_points(k, windows.shape[1])
        km = KMeans(n_clusters=k, init=init, n_init=1, random_state=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ConvergenceWarning on duplicate points
            km.fit(windows)
        return km.cluster_centers_.astype(float), km.labels_

    @classmethod
    def _sequences_log_likelihood(cls, params: dict, symbols: np.ndarray,
                                  lengths: np.ndarray) -> float:
        """Total log-likelihood of concatenated symbol sequences under one HMM."""
        start = params["startprob"][None]
        emis = params["emissionprob"][None]
        step = cls._step_matrices(params["transmat"][None], emis)
        bounds = np.concatenate([[0], np.cumsum(lengths)])
        return float(sum(cls._forward(start, emis, step, symbols[a:b])[0]
                         for a, b in zip(bounds[:-1], bounds[1:], strict=True)))

    def _train_hmm(self, symbols: np.ndarray, lengths: np.ndarray, k: int,
                   seeds: np.ndarray) -> tuple[dict, float]:
        from hmmlearn.hmm import CategoricalHMM

        s = int(self.n_states)
        x = symbols.reshape(-1, 1).astype(np.int64)
        best: tuple[dict, float] | None = None
        hmm_log = logging.getLogger("hmmlearn")
        previous = hmm_log.level
        hmm_log.setLevel(logging.ERROR)  # "not converging" / degenerate-solution chatter
        try:
            for seed in seeds:
                rng = np.random.default_rng(int(seed))
                model = CategoricalHMM(n_components=s, n_features=k, n_iter=int(self.n_iter),
                                       tol=float(self.tol), params="ste", init_params="",
                                       implementation="scaling", random_state=int(seed))
                # Own start: uniform start, sticky random transitions, random emissions.
                model.startprob_ = np.full(s, 1.0 / s)
                model.transmat_ = 0.5 * np.eye(s) + 0.5 * rng.dirichlet(np.ones(s), size=s)
                model.emissionprob_ = rng.dirichlet(np.ones(k), size=s)
                with np.errstate(all="ignore"):
                    model.fit(x, lengths)
                params = {
                    "startprob": _smooth(model.startprob_[None, :], TRANSITION_FLOOR)[0],
                    "transmat": _smooth(model.transmat_, TRANSITION_FLOOR),
                    "emissionprob": _smooth(model.emissionprob_, float(self.emission_floor)),
                }
                ll = self._sequences_log_likelihood(params, x[:, 0], lengths)
                _log.debug("rotation HMM restart seed %d: log-likelihood %.3f", seed, ll)
                if math.isfinite(ll) and (best is None or ll > best[1]):
                    best = (params, ll)
        finally:
            hmm_log.setLevel(previous)
        if best is None:
            raise ConfigurationError("RotationClassifier.fit: every EM restart gave a non-finite "
                                     "log-likelihood")
        return best

    # ------------------------------------------------------------- inference
    def _prepare(self) -> None:
        """Cache the k-NN arrays (private, rebuilt from the ``_`` attributes).

        The training windows are centred on their mean (float32 precision) and
        augmented so that one matrix product gives all squared distances. For
        the exact shortcut of :meth:`_symbols_many` the distinct augmented
        windows are kept too (in float64), with their multiplicity and label.
        """
        w = self.train_windows_
        self._k = min(int(self.n_neighbors), len(w))
        self._centre = w.mean(axis=0)
        c32 = (w - self._centre).astype(np.float32)
        # (d + 1, N): [q, 1] @ aug = |w|^2 - 2 q.w, the squared distance minus |q|^2.
        self._w_aug = np.ascontiguousarray(
            np.concatenate([-2.0 * c32, (c32 * c32).sum(axis=1, keepdims=True)], axis=1).T)
        self._distinct = None
        if self._k <= _ARGMIN_MAX_K:
            cols, first, inverse, counts = np.unique(self._w_aug.T, axis=0, return_index=True,
                                                     return_inverse=True, return_counts=True)
            labels = self.train_symbols_[first]
            # Worth it when windows repeat (many upright ones); every copy of a window
            # must carry the same label, and there must be one beyond the k nearest.
            if (self._k < len(cols) <= len(w) // 2
                    and (labels[inverse.reshape(-1)] == self.train_symbols_).all()):
                aug = np.ascontiguousarray(cols.T, dtype=np.float64)  # (d + 1, U)
                nu = len(aug) * _FLOAT32_UNIT_ROUNDOFF
                gamma = 1.5 * nu / (1.0 - nu)  # with a margin for the float64 side
                self._distinct = (aug, gamma * np.abs(aug).max(axis=1), counts, labels)
        self._zero_symbol = None
        if self._distinct is not None:
            symbol, unsure = self._certified_symbols(np.zeros((1, w.shape[1])))
            if not unsure[0]:
                self._zero_symbol = int(symbol[0])

    def _stack_models(self) -> None:
        m = [self.models_[False], self.models_[True]]
        self._start = np.stack([p["startprob"] for p in m])  # (2, S)
        self._trans = np.stack([p["transmat"] for p in m])  # (2, S, S)
        self._emis = np.stack([p["emissionprob"] for p in m])  # (2, S, K)
        self._step = self._step_matrices(self._trans, self._emis)  # (2, K, S, S)
        self._emis_by_symbol = np.ascontiguousarray(self._emis.transpose(0, 2, 1))  # (2, K, S)
        # Symbol K is the padding of batched sequences: the identity step.
        s = self._trans.shape[1]
        self._step_padded = np.concatenate(
            [self._step, np.broadcast_to(np.eye(s), (len(m), 1, s, s))], axis=1)  # (2, K + 1, S, S)
        # (symbol, length) -> log-likelihoods (M,) of that symbol repeated (see _forward_many)
        self._uniform_cache: dict[tuple[int, int], np.ndarray] = {}

    def assign_symbols(self, sequence: np.ndarray) -> np.ndarray:
        """Codebook symbols of one feature sequence by k-NN majority vote.

        Each window gets the K-means label most common among its
        ``n_neighbors`` nearest training windows (Euclidean); a tie goes to the
        tied label of the nearest neighbour.

        Parameters
        ----------
        sequence : ndarray, shape (W, d)

        Returns
        -------
        ndarray of int, shape (W,)
            Symbols in ``0 .. n_symbols_ - 1``.
        """
        self._check_fitted()
        (a,) = _as_sequences([sequence], self.n_features_in_, "RotationClassifier.assign_symbols")
        return self._symbols_many([a])

    def _queries(self, x: np.ndarray) -> np.ndarray:
        """Centred, augmented float32 query windows ``[x - centre, 1]``, shape (W, d + 1)."""
        q = np.ones((len(x), x.shape[1] + 1), dtype=np.float32)
        q[:, :-1] = x - self._centre
        return q

    def _symbols(self, x: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Symbols of one sequence by brute force: all float32 distances (the reference).

        ``rows`` (int indices into ``x``) limits the neighbour search to those
        windows; the distances are those of the whole sequence all the same.
        """
        q = self._queries(x)
        dist = q @ self._w_aug  # (W, N): squared distance minus |q|^2, same order per row
        if rows is not None:
            dist = dist[rows]
        k = self._k
        n_win = len(dist)
        if k <= _ARGMIN_MAX_K:
            rows = np.arange(n_win)
            nearest = np.empty((n_win, k), dtype=np.intp)
            for j in range(k):
                nearest[:, j] = dist.argmin(axis=1)
                if j + 1 < k:
                    dist[rows, nearest[:, j]] = np.inf
        else:
            part = np.argpartition(dist, k - 1, axis=1)[:, :k]
            order = np.argsort(np.take_along_axis(dist, part, axis=1), axis=1, kind="stable")
            nearest = np.take_along_axis(part, order, axis=1)
        return self._vote(self.train_symbols_[nearest])

    @staticmethod
    def _vote(labels: np.ndarray) -> np.ndarray:
        """Majority label of each row of neighbour labels (W, k), nearest first; ties to the nearest."""
        k = labels.shape[1]
        if k == 1:
            return labels[:, 0]
        if k == 3:
            # Two or three agree -> that label; all differ -> the nearest's.
            return np.where(labels[:, 1] == labels[:, 2], labels[:, 1], labels[:, 0])
        votes = (labels[:, :, None] == labels[:, None, :]).sum(axis=2)  # (W, k)
        first_best = np.argmax(votes == votes.max(axis=1, keepdims=True), axis=1)
        return labels[np.arange(len(labels)), first_best]

    def _symbols_many(self, seqs: list[np.ndarray]) -> np.ndarray:
        """Symbols of several sequences, concatenated, shape (sum W_i,); equal to :meth:`_symbols`.

        A shortcut (:meth:`_certified_symbols`) finds the nearest windows among
        the distinct training windows and keeps its answer where it provably
        equals the float32 brute force; windows it cannot decide get
        :meth:`_symbols` (with the distances of their whole sequence). Upright windows (all
        features 0, the most common query) get the symbol certified for them
        once in :meth:`_prepare`.
        """
        x = seqs[0] if len(seqs) == 1 else np.concatenate(seqs)
        if self._distinct is None:
            return np.concatenate([self._symbols(s) for s in seqs])
        if self._zero_symbol is None:
            rows = None
            out, unsure = self._certified_symbols(x)
        else:
            rows = np.flatnonzero(x.any(axis=1))
            out = np.full(len(x), self._zero_symbol, dtype=np.intp)
            if not rows.size:
                return out
            out[rows], unsure = self._certified_symbols(x[rows])
        if unsure.any():
            bad = np.flatnonzero(unsure) if rows is None else rows[unsure]
            bounds = np.cumsum([0] + [len(s) for s in seqs])
            owner = np.searchsorted(bounds, bad, side="right") - 1
            for i in np.unique(owner).tolist():
                mine = bad[owner == i]
                out[mine] = self._symbols(seqs[i], mine - bounds[i])
        return out

    def _certified_symbols(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """k-NN symbols of windows (W, d) among the distinct training windows, and where unsure.

        The distances to the distinct windows are computed in float64 from the
        same float32 operands as :meth:`_symbols` (products of float32 numbers
        are exact in float64), so they are within ``gamma_n sum_c |q_c a_c|``
        (n-term dot product, see ``_FLOAT32_UNIT_ROUNDOFF``) of the float32
        distances that decide :meth:`_symbols`. A window's symbol is certain
        when the candidates deciding its k nearest are further apart than twice
        that bound, or when every window float32 could rank among its k nearest
        has the same label.

        Returns
        -------
        symbols : ndarray of int, shape (W,)
        unsure : ndarray of bool, shape (W,)
            Where ``symbols`` may differ from :meth:`_symbols`.
        """
        aug, col_bound, counts, labels = self._distinct
        k = self._k
        q = self._queries(x).astype(np.float64)
        dist = q @ aug  # (W, U)
        n_win = len(q)
        rows = np.arange(n_win)
        # The k + 1 nearest distinct windows, ascending: they hold the k neighbours and the next one.
        cand = np.empty((n_win, k + 1), dtype=np.intp)
        d = np.empty((n_win, k + 1))
        for j in range(k + 1):
            c = cand[:, j] = dist.argmin(axis=1)
            d[:, j] = dist[rows, c]
            dist[rows, c] = np.inf
        # Neighbour p (0-based) is a copy of the candidate whose copies end after p.
        group = (counts[cand].cumsum(axis=1)[:, None, :] <= np.arange(k)[None, :, None]).sum(axis=2)
        cand_labels = labels[cand]  # (W, k + 1)
        symbols = self._vote(np.take_along_axis(cand_labels, group, axis=1))
        # Twice the error bound: float32 may order two distances closer than that either way.
        bound = 2.0 * (np.abs(q) @ col_bound + 1e-37)[:, None]
        last = group[:, -1:]  # candidate holding neighbour k - 1
        ordered = ~(((d[:, 1:] - d[:, :-1]) <= bound) & (np.arange(k) <= last)).any(axis=1)
        limit = np.take_along_axis(d, last, axis=1) + bound  # float32 may rank up to here among the k
        same = ((cand_labels == cand_labels[:, :1]) | (d > limit)).all(axis=1)
        unsure = ~ordered & same
        if unsure.any():
            # All candidates in reach share a label: sure when no other window with
            # another label is in reach either (the candidates are masked in dist).
            sub = np.flatnonzero(unsure)
            other = dist[sub]
            other[labels[None, :] == cand_labels[sub, :1]] = np.inf
            unsure[sub] = other.min(axis=1) <= limit[sub, 0]
        return symbols, unsure | ~(ordered | same)

    @staticmethod
    def _step_matrices(trans: np.ndarray, emis: np.ndarray) -> np.ndarray:
        """Forward step matrices per symbol, ``P[m, o, i, j] = A[m, i, j] * B[m, j, o]``.

        Parameters
        ----------
        trans : ndarray, shape (M, S, S)
        emis : ndarray, shape (M, S, K)

        Returns
        -------
        ndarray, shape (M, K, S, S)
        """
        return np.ascontiguousarray(trans[:, None, :, :] * emis.transpose(0, 2, 1)[:, :, None, :])

    @staticmethod
    def _forward(start: np.ndarray, emis: np.ndarray, step: np.ndarray,
                 o: np.ndarray) -> np.ndarray:
        """Log-likelihood of one symbol sequence under M discrete HMMs at once.

        The forward recursion ``alpha_t = (alpha_{t-1} A) * B[:, o_t]`` is the
        product of the step matrices ``P[o_1] P[o_2] ...`` (see
        :meth:`_step_matrices`), evaluated as a balanced tree of batched
        matrix products, renormalised every third level with the log of the
        scale factors accumulated. That costs a few numpy calls per doubling of
        the length instead of per sample, and equals the scaled forward
        algorithm (hmmlearn's ``score``) to rounding.

        Parameters
        ----------
        start : ndarray, shape (M, S)
            Initial state distributions.
        emis : ndarray, shape (M, S, K)
            Emission distributions.
        step : ndarray, shape (M, K, S, S)
            From :meth:`_step_matrices`.
        o : ndarray of int, shape (T,), T >= 1
            Symbols.

        Returns
        -------
        ndarray, shape (M,)
            Natural-log likelihoods ``log P(o | lambda_m)``.

        Notes
        -----
        Renormalising only every third level is exact unless an 8-step
        product shrinks towards the float64 range (below 1e-150; with the
        emission floor an 8-step product is >= (emission_floor / K)^8, ~1e-38
        for the defaults); then, or when a result comes out non-finite, the
        product is recomputed renormalising every level.
        A sequence impossible under a model gives ``-inf``.
        """
        with np.errstate(divide="ignore", invalid="ignore", under="ignore"):
            out, smallest = RotationClassifier._forward_tree(start, emis, step, o, every=3)
            if not (smallest > _TINY_TOTAL and np.isfinite(out).all()):
                out, _ = RotationClassifier._forward_tree(start, emis, step, o, every=1)
                out = np.where(np.isnan(out), -np.inf, out)
        return out

    @staticmethod
    def _forward_tree(start: np.ndarray, emis: np.ndarray, step: np.ndarray,
                      o: np.ndarray, every: int) -> tuple[np.ndarray, float]:
        """:meth:`_forward`, renormalising every ``every``-th tree level.

        Returns the log-likelihoods (M,) and the smallest renormalisation total.
        """
        n_models, s = start.shape
        alpha = start * emis[:, :, o[0]]
        scale = alpha.sum(axis=1)
        alpha /= scale[:, None]
        log_scale = np.log(scale)
        smallest = float(scale.min())
        steps = len(o) - 1
        if steps > 0:
            size = 1 << (steps - 1).bit_length()
            mats = np.empty((n_models, size, s, s))
            np.take(step, o[1:], axis=1, out=mats[:, :steps])
            mats[:, steps:] = np.eye(s)
            level = 0
            while mats.shape[1] > 1:
                mats = mats[:, 0::2] @ mats[:, 1::2]
                level += 1
                if level % every == 0 or mats.shape[1] == 1:
                    total = mats.sum(axis=(2, 3))  # (M, n)
                    smallest = min(smallest, float(total.min()))
                    mats /= total[:, :, None, None]
                    log_scale += np.log(total).sum(axis=1)
            alpha = (alpha[:, None, :] @ mats[:, 0])[:, 0]
            log_scale += np.log(alpha.sum(axis=1))
        return log_scale, smallest

    def _forward_many(self, symbols: np.ndarray, bounds: list[int]) -> np.ndarray:
        """:meth:`_forward` of the sequences ``symbols[bounds[i]:bounds[i + 1]]``, shape (n, M).

        A sequence of one repeated symbol (an action upright throughout repeats
        the upright symbol) has a log-likelihood that depends only on that
        symbol and its length: it is computed once and kept
        (:data:`_UNIFORM_CACHE_SIZE` of them per model). The others go through
        :meth:`_forward_groups`.
        """
        n = len(bounds) - 1
        out = np.empty((n, len(self._start)))
        if n == 0:
            return out
        starts = np.asarray(bounds[:-1], dtype=np.intp)
        first = symbols[starts]
        # uniform: no symbol differs from its sequence's first (one reduceat over the changes)
        changes = np.empty(len(symbols), dtype=np.intp)
        changes[0] = 0
        np.not_equal(symbols[1:], symbols[:-1], out=changes[1:])
        changes[starts] = 0
        uniform = ~np.add.reduceat(changes, starts).astype(bool)
        cache = self.__dict__.setdefault("_uniform_cache", {})
        todo: list[int] = []
        fill: list[tuple[int, tuple[int, int]]] = []
        pending: dict[tuple[int, int], int] = {}
        for i, (u, sym) in enumerate(zip(uniform.tolist(), first.tolist(), strict=True)):
            if not u:
                todo.append(i)
                continue
            key = (sym, bounds[i + 1] - bounds[i])
            row = cache.get(key)
            if row is not None:
                out[i] = row
                continue
            if key not in pending:
                pending[key] = i
                todo.append(i)
            fill.append((i, key))
        if todo:
            out[todo] = self._forward_groups(symbols, bounds, todo)
        if pending:
            if len(cache) + len(pending) > _UNIFORM_CACHE_SIZE:
                cache.clear()
            for key, i in pending.items():
                cache[key] = out[i].copy()
            for i, key in fill:
                out[i] = cache[key]
        return out

    def _forward_groups(self, symbols: np.ndarray, bounds: list[int], which: list[int]) -> np.ndarray:
        """:meth:`_forward` of the sequences ``which`` (indices into ``bounds``), shape (len(which), M).

        Sequences whose product trees have the same size are evaluated together,
        one tree of stacked matrix products for all of them (padded with the
        identity step); the arithmetic of each sequence is the one of
        :meth:`_forward_tree` with ``every=3``, whatever else is in the batch.
        Each distinct node of a tree level (the same pair of children: an
        upright stretch repeats one symbol) is multiplied out once; a product
        depends only on its factors, so this changes no result. When a group
        needs the every-level recomputation, its sequences get :meth:`_forward`
        one by one.
        """
        start, emis = self._start, self._emis
        pad = emis.shape[2]  # index of the identity step in self._step_padded
        lengths = [bounds[i + 1] - bounds[i] for i in which]
        sizes = [0 if n < 2 else 1 << (n - 2).bit_length() for n in lengths]
        out = np.empty((len(which), len(start)))
        with np.errstate(divide="ignore", invalid="ignore", under="ignore"):
            for size in sorted(set(sizes)):
                members = [r for r, z in enumerate(sizes) if z == size]
                seqs = [which[r] for r in members]
                alpha = start[:, None, :] * self._emis_by_symbol[:, symbols[[bounds[i] for i in seqs]]]
                scale = alpha.sum(axis=2)  # (M, B)
                alpha /= scale[:, :, None]
                log_scale = np.log(scale)
                smallest = float(scale.min())
                if size:
                    idx = np.full((len(members), size), pad, dtype=np.intp)
                    for row, (r, i) in enumerate(zip(members, seqs, strict=True)):
                        idx[row, :lengths[r] - 1] = symbols[bounds[i] + 1:bounds[i + 1]]
                    # node j of a level is table[:, ids[b, j]]: the distinct products only
                    table, ids = self._step_padded, idx  # (M, U, S, S), (B, n)
                    level = 0
                    while ids.shape[1] > 1:
                        pairs = ids[:, 0::2] * table.shape[1]
                        pairs += ids[:, 1::2]
                        seen = np.zeros(table.shape[1] ** 2, dtype=bool)
                        seen[pairs] = True
                        distinct = np.flatnonzero(seen)  # the pairs present, numbered in order
                        number = np.empty(len(seen), dtype=np.intp)
                        number[distinct] = np.arange(len(distinct))
                        left, right = np.divmod(distinct, table.shape[1])
                        table = np.take(table, left, axis=1) @ np.take(table, right, axis=1)
                        ids = number[pairs]
                        level += 1
                        if level % 3 == 0 or ids.shape[1] == 1:
                            total = table.sum(axis=(2, 3))  # (M, U)
                            smallest = min(smallest, float(total.min()))
                            table /= total[:, :, None, None]
                            log_scale += np.take(np.log(total), ids, axis=1).sum(axis=2)  # (M, B, n), as before
                    alpha = (alpha[:, :, None, :] @ np.take(table, ids[:, 0], axis=1))[:, :, 0]
                    log_scale += np.log(alpha.sum(axis=2))
                if smallest > _TINY_TOTAL and np.isfinite(log_scale).all():
                    out[members] = log_scale.T
                else:
                    for r, i in zip(members, seqs, strict=True):
                        out[r] = self._forward(start, emis, self._step, symbols[bounds[i]:bounds[i + 1]])
        return out

    def log_likelihoods(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        """Log-likelihood of each sequence under both HMMs.

        Parameters
        ----------
        sequences : sequence of ndarray, shape (W_i, d)

        Returns
        -------
        ndarray, shape (n, 2)
            Columns ``[log P(o | lambda_noR), log P(o | lambda_r)]``, nats.
        """
        self._check_fitted()
        seqs = _as_sequences(sequences, self.n_features_in_, "RotationClassifier.log_likelihoods")
        if not seqs:
            return np.empty((0, 2))
        bounds = [0]
        for s in seqs:
            bounds.append(bounds[-1] + len(s))
        return self._forward_many(self._symbols_many(seqs), bounds)

    def decision_function(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        """``log P(o | lambda_r) - log P(o | lambda_noR)`` per sequence, shape (n,)."""
        ll = self.log_likelihoods(sequences)
        return ll[:, 1] - ll[:, 0]

    def predict(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        """Eq. 1: True (rotation) where the rotation model is more likely, shape (n,).

        A tie (equal log-likelihoods) is classified as no rotation.
        """
        return self.decision_function(sequences) > 0

    def score(self, sequences: Sequence[np.ndarray], y, sample_weight=None) -> float:
        """Accuracy of :meth:`predict` against boolean labels ``y`` (n,)."""
        pred = self.predict(sequences)
        y = np.asarray(y).astype(bool)
        if y.shape != pred.shape:
            raise ConfigurationError(f"score: expected y of shape {pred.shape}, got {y.shape}")
        if sample_weight is None:
            return float(np.mean(pred == y)) if len(y) else float("nan")
        w = np.asarray(sample_weight, dtype=float)
        return float(np.sum(w * (pred == y)) / np.sum(w))

    # --------------------------------------------------------- serialisation
    def to_dict(self) -> dict:
        """The fitted classifier as plain JSON values.

        Returns
        -------
        dict
            ``format``, ``version``, ``params`` (hyper-parameters),
            ``n_features_in``, ``n_symbols``, ``codebook`` (K, d),
            ``train_windows`` (N, d), ``train_symbols`` (N,), ``models``
            (``no_rotation`` / ``rotation``, each ``startprob`` (S,),
            ``transmat`` (S, S), ``emissionprob`` (S, K)) and
            ``log_likelihood`` per model; arrays as nested lists.
        """
        self._check_fitted()
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "params": {k: (v.item() if isinstance(v, np.generic) else v)
                       for k, v in self.get_params().items()},
            "n_features_in": int(self.n_features_in_),
            "n_symbols": int(self.n_symbols_),
            "codebook": self.codebook_.tolist(),
            "train_windows": self.train_windows_.tolist(),
            "train_symbols": self.train_symbols_.tolist(),
            "models": {_MODEL_KEYS[label]: {name: self.models_[label][name].tolist()
                                            for name in _PARAM_NAMES}
                       for label in (False, True)},
            "log_likelihood": {_MODEL_KEYS[label]: float(self.log_likelihood_[label])
                               for label in (False, True)},
        }

    @classmethod
    def from_dict(cls, d: dict, *, source: str | None = None) -> RotationClassifier:
        """Rebuild a fitted classifier from :meth:`to_dict` output, validating it.

        The record is read in four steps, each validating its part
        (:class:`_ModelRecord`): format and version, hyper-parameters,
        codebook (with the training windows and their symbols), and each
        HMM's arrays.

        Parameters
        ----------
        d : dict
        source : str, optional
            Names the file in error messages.

        Raises
        ------
        ConfigurationError
            A missing or unknown field, or an array of the wrong shape or
            values, naming the field (e.g. ``models.rotation.transmat``).
        """
        record = _ModelRecord(d, source)
        record.check_format()
        self = record.estimator(cls)
        n_feat, codebook, windows, symbols = record.codebook(max_symbols=int(self.n_symbols))
        models = record.models(n_states=int(self.n_states), n_symbols=len(codebook),
                               emission_floor=self.emission_floor)
        self.n_features_in_ = n_feat
        self.n_symbols_ = len(codebook)
        self.codebook_ = codebook
        self.train_windows_ = windows
        self.train_symbols_ = symbols
        self.classes_ = np.array([False, True])
        self.models_ = models
        self.log_likelihood_ = record.log_likelihood()
        self._prepare()
        self._stack_models()
        return self

    def save(self, path: str | os.PathLike) -> None:
        """Write :meth:`to_dict` to a JSON file (atomically: temp file, then rename)."""
        data = self.to_dict()
        path = Path(path)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent or ".")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(data, fh, separators=(",", ":"), allow_nan=False)
                fh.write("\n")
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; a model file is shared data
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @classmethod
    def load(cls, path: str | os.PathLike) -> RotationClassifier:
        """Read a model written by :meth:`save`.

        Raises
        ------
        ConfigurationError
            The file is missing, not JSON (with its line), or not a valid model.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigurationError(f"{path}: rotation model file not found") from None
        except OSError as exc:
            raise ConfigurationError(f"{path}: cannot read rotation model: {exc}") from None
        except UnicodeDecodeError as exc:
            raise ConfigurationError(
                f"{path}: not a rotation model (not UTF-8 text at byte {exc.start}); expected the "
                f"JSON written by `knowledge train-rotation`") from None
        return cls._from_text(text, str(path))

    @classmethod
    def _from_text(cls, text: str, source: str) -> RotationClassifier:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigurationError(f"{source}, line {exc.lineno}: expected a JSON rotation model: "
                                     f"{exc.msg}") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def load_packaged(cls, name: str = "default") -> RotationClassifier:
        """Load the shipped model ``knowledge/data/rotation_<name>.json``.

        Raises
        ------
        ConfigurationError
            Bad name, or the file is missing (regenerate it with
            ``knowledge train-rotation``) or invalid.
        """
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name) or ".." in name:
            raise ConfigurationError(f"rotation model name: expected letters, digits, '_', '-' or '.', "
                                     f"got {name!r}")
        filename = f"rotation_{name}.json"
        resource = importlib.resources.files("knowledge").joinpath("data").joinpath(filename)
        try:
            text = resource.read_text(encoding="utf-8")
        except (FileNotFoundError, NotADirectoryError):
            raise ConfigurationError(
                f"packaged rotation model knowledge/data/{filename} not found; regenerate it with "
                f"`knowledge train-rotation`") from None
        return cls._from_text(text, f"knowledge/data/{filename}")


class _ModelRecord:
    """Reads and validates the parts of a :meth:`RotationClassifier.to_dict` record.

    Every error is a :class:`ConfigurationError` naming the file (``source``)
    and the field: ``"<source>: rotation model field '<field>': <problem>"``.

    Parameters
    ----------
    d : object
        The decoded JSON record.
    source : str or None
        File it was read from.
    """

    #: Top-level fields a record must have.
    REQUIRED = ("params", "n_features_in", "n_symbols", "codebook", "train_windows",
                "train_symbols", "models")

    def __init__(self, d: object, source: str | None):
        self.d = d
        self.where = f"{source}: " if source else ""

    # ------------------------------------------------------------ primitives
    def fail(self, field: str, msg: str) -> ConfigurationError:
        return ConfigurationError(f"{self.where}rotation model field '{field}': {msg}")

    def integer(self, field: str, value: object, low: int) -> int:
        """``value`` as an integer >= ``low`` (booleans rejected)."""
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise self.fail(field, f"expected an integer >= {low}, got {value!r}")
        return value

    def array(self, field: str, value: object, shape: tuple, dtype=float) -> np.ndarray:
        """``value`` as an array of exactly ``shape`` (finite, for floats)."""
        try:
            a = np.asarray(value, dtype=dtype)
        except (TypeError, ValueError):
            raise self.fail(field, f"expected a numeric array of shape {shape}") from None
        if a.shape != shape:
            raise self.fail(field, f"expected shape {shape}, got {a.shape}")
        if dtype is float and not np.isfinite(a).all():
            raise self.fail(field, "expected finite numbers")
        return a

    # ----------------------------------------------------------------- steps
    def check_format(self) -> None:
        """Step 1: a JSON object of this format and version, with every required field."""
        d = self.d
        if not isinstance(d, dict):
            raise ConfigurationError(
                f"{self.where}rotation model: expected a JSON object, got {type(d).__name__}")
        if d.get("format") != FORMAT:
            raise self.fail("format", f"expected {FORMAT!r}, got {d.get('format')!r}")
        if d.get("version") != FORMAT_VERSION:
            raise self.fail("version", f"expected {FORMAT_VERSION}, got {d.get('version')!r}")
        for key in self.REQUIRED:
            if key not in d:
                raise self.fail(key, "missing")

    def estimator(self, cls: type[RotationClassifier]) -> RotationClassifier:
        """Step 2: an unfitted ``cls`` with the record's known, valid hyper-parameters."""
        params = self.d["params"]
        if not isinstance(params, dict):
            raise self.fail("params", "expected an object of hyper-parameters")
        allowed = set(cls().get_params())
        unknown = sorted(set(params) - allowed)
        if unknown:
            raise self.fail(f"params.{unknown[0]}",
                            f"unknown hyper-parameter; expected one of {sorted(allowed)}")
        model = cls(**params)
        try:
            model._check_params()
        except ConfigurationError as exc:
            raise ConfigurationError(f"{self.where}rotation model field 'params': {exc}") from None
        return model

    def codebook(self, max_symbols: int) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """Step 3: the codebook and the training windows with their symbols.

        Parameters
        ----------
        max_symbols : int
            ``params.n_symbols``: the codebook may be smaller, never larger.

        Returns
        -------
        n_features : int
            ``d``.
        codebook : ndarray, shape (K, d)
        windows : ndarray, shape (N, d)
        symbols : ndarray of int, shape (N,)
            Each in ``0 .. K - 1``.
        """
        d = self.d
        n_feat = self.integer("n_features_in", d["n_features_in"], 1)
        k = self.integer("n_symbols", d["n_symbols"], 1)
        if k > max_symbols:
            raise self.fail("n_symbols", f"expected at most params.n_symbols = {max_symbols}, got {k}")
        codebook = self.array("codebook", d["codebook"], (k, n_feat))
        tw = d["train_windows"]
        n = len(tw) if isinstance(tw, list) else -1
        if n < 1:
            raise self.fail("train_windows", "expected a non-empty list of windows")
        windows = self.array("train_windows", tw, (n, n_feat))
        ts = d["train_symbols"]
        if not (isinstance(ts, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in ts)):
            raise self.fail("train_symbols", "expected a list of integers")
        symbols = self.array("train_symbols", ts, (n,), dtype=np.intp)
        if symbols.min() < 0 or symbols.max() >= k:
            raise self.fail("train_symbols",
                            f"expected symbols in 0..{k - 1}, got {symbols.min()}..{symbols.max()}")
        return n_feat, codebook, windows, symbols

    def models(self, n_states: int, n_symbols: int, emission_floor: float) -> dict:
        """Step 4: both HMMs, ``{False: {...}, True: {...}}``, each validated by :meth:`hmm`."""
        models_in = self.d["models"]
        if not isinstance(models_in, dict):
            raise self.fail("models", "expected an object with 'no_rotation' and 'rotation'")
        return {label: self.hmm(key, models_in.get(key), n_states, n_symbols, emission_floor)
                for label, key in _MODEL_KEYS.items()}

    def hmm(self, key: str, m: object, n_states: int, n_symbols: int,
            emission_floor: float) -> dict[str, np.ndarray]:
        """One HMM's arrays: probability rows of the right shapes, emissions smoothed.

        Returns
        -------
        dict
            ``startprob`` (S,), ``transmat`` (S, S), ``emissionprob`` (S, K).
        """
        if not isinstance(m, dict):
            raise self.fail(f"models.{key}", "missing")
        s, k = n_states, n_symbols
        shapes = {"startprob": (s,), "transmat": (s, s), "emissionprob": (s, k)}
        out = {}
        for name, shape in shapes.items():
            field = f"models.{key}.{name}"
            if name not in m:
                raise self.fail(field, "missing")
            a = self.array(field, m[name], shape)
            if (a < 0).any() or not np.allclose(a.sum(axis=-1), 1.0, atol=1e-6):
                raise self.fail(field, "expected non-negative probabilities summing to 1 per row")
            low = emission_floor / k * (1.0 - 1e-9)
            if name == "emissionprob" and a.min() < low:
                raise self.fail(field, f"expected every probability >= emission_floor / n_symbols = "
                                       f"{low:.3g} (smoothed emissions), got {a.min():.3g}")
            out[name] = a
        return out

    def log_likelihood(self) -> dict[bool, float]:
        """The training log-likelihood of each model (optional field; NaN when absent)."""
        ll_in = self.d.get("log_likelihood", {})
        return {label: float(ll_in.get(key, float("nan"))) if isinstance(ll_in, dict)
                else float("nan") for label, key in _MODEL_KEYS.items()}
