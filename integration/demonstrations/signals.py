"""Smooth and random signals the human and sensor models are built from.

Every function that draws takes a ``numpy.random.Generator``; none keeps state.
"""

from __future__ import annotations

import numpy as np


def smoothstep(x: np.ndarray) -> np.ndarray:
    """Minimum-jerk (quintic) step from 0 to 1 over ``x`` in ``[0, 1]``, clipped outside.

    Parameters
    ----------
    x : ndarray, any shape

    Returns
    -------
    ndarray, same shape; zero velocity and acceleration at both ends.
    """
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


def plateau(x: np.ndarray, start: float, stop: float, edge: float) -> np.ndarray:
    """Flat-top window: 0 outside ``[start, stop]``, 1 inside, smooth edges of width ``edge``.

    Parameters
    ----------
    x : ndarray, shape (T,)
    start, stop, edge : float
        In the units of ``x``; ``edge > 0``.

    Returns
    -------
    ndarray, shape (T,), in ``[0, 1]``
    """
    edge = max(float(edge), 1e-9)
    return smoothstep((x - start) / edge) * smoothstep((stop - x) / edge)


def eased_ramp(x: np.ndarray, edge: float) -> np.ndarray:
    """Ramp from 0 to 1 over ``x`` in ``[0, 1]`` at constant slope, with smooth ends.

    The slope rises and falls over ``edge`` at either end (a trapezoidal velocity
    profile), so a path parameterised by it moves at the pace of its driver.

    Parameters
    ----------
    x : ndarray, any shape
    edge : float
        Width of the eased ends, in ``(0, 0.5]``.

    Returns
    -------
    ndarray, same shape, clipped to ``[0, 1]``.
    """
    grid = np.linspace(0.0, 1.0, 1001)
    v = plateau(grid, 0.0, 1.0, edge)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
    return np.interp(np.clip(x, 0.0, 1.0), grid, cum / cum[-1])


def smooth_noise(rng: np.random.Generator, x: np.ndarray, n_dims: int,
                 cycles: tuple[float, float], n_terms: int = 4) -> np.ndarray:
    """Smooth random curves: sums of sinusoids with random frequency and phase.

    Parameters
    ----------
    rng : numpy.random.Generator
    x : ndarray, shape (T,)
        Abscissa (a phase in ``[0, 1]`` or time in s).
    n_dims : int
        Number of independent curves.
    cycles : (float, float)
        Range of frequencies, cycles per unit of ``x``.
    n_terms : int
        Sinusoids per curve; amplitudes fall as 1/frequency.

    Returns
    -------
    ndarray, shape (T, n_dims)
        Each column scaled so its largest magnitude over ``x`` is 1.
    """
    x = np.asarray(x, dtype=float)
    f = rng.uniform(cycles[0], cycles[1], size=(n_terms, n_dims))
    phase = rng.uniform(0.0, 2 * np.pi, size=(n_terms, n_dims))
    amp = rng.uniform(0.5, 1.0, size=(n_terms, n_dims)) / f
    out = np.zeros((x.shape[0], n_dims))
    for k in range(n_terms):  # n_terms is a handful; vectorised over samples
        out += amp[k] * np.sin(2 * np.pi * f[k] * x[:, None] + phase[k])
    peak = np.abs(out).max(axis=0) if x.size else np.ones(n_dims)
    return out / np.maximum(peak, 1e-12)


def tremor(rng: np.random.Generator, t: np.ndarray, amplitude: float, n_dims: int,
           band_hz: tuple[float, float] = (8.0, 12.0)) -> np.ndarray:
    """Physiological tremor: narrow-band oscillation with a slowly varying envelope.

    Parameters
    ----------
    rng : numpy.random.Generator
    t : ndarray, shape (T,)
        Time, s.
    amplitude : float
        Typical peak amplitude (the RMS is about half of it), in the caller's units.
    n_dims : int
    band_hz : (float, float)
        Range the centre frequency is drawn from, Hz.

    Returns
    -------
    ndarray, shape (T, n_dims)
    """
    t = np.asarray(t, dtype=float)
    f0 = rng.uniform(*band_hz)
    out = np.zeros((t.shape[0], n_dims))
    for _ in range(3):
        f = f0 + rng.normal(0.0, 0.4, size=n_dims)
        ph = rng.uniform(0.0, 2 * np.pi, size=n_dims)
        out += np.sin(2 * np.pi * f * t[:, None] + ph)
    fm = rng.uniform(0.2, 0.8)
    env = 1.0 + 0.4 * np.sin(2 * np.pi * fm * t + rng.uniform(0.0, 2 * np.pi))
    # three unit sinusoids sum to RMS ~1.22; scale to RMS ~ amplitude / 2
    return out * env[:, None] * (amplitude / 2.45)


def colored_noise(rng: np.random.Generator, n: int, dt: float, correlation_time: float,
                  n_dims: int) -> np.ndarray:
    """Unit-variance noise with a first-order (AR(1)-like) spectrum, made by FFT filtering.

    Parameters
    ----------
    rng : numpy.random.Generator
    n : int
        Samples.
    dt : float
        Sample period, s.
    correlation_time : float
        Time constant of the low-pass, s.
    n_dims : int

    Returns
    -------
    ndarray, shape (n, n_dims)
    """
    if n < 2:
        return rng.standard_normal((n, n_dims))
    m = 2 * n  # padding: no wrap-around correlation between the ends
    white = rng.standard_normal((m, n_dims))
    spec = np.fft.rfft(white, axis=0)
    f = np.fft.rfftfreq(m, dt)
    gain = 1.0 / np.sqrt(1.0 + (2 * np.pi * f * correlation_time) ** 2)
    x = np.fft.irfft(spec * gain[:, None], n=m, axis=0)[:n]
    sd = x.std(axis=0)
    return x / np.maximum(sd, 1e-12)


def burst_mask(rng: np.random.Generator, n: int, fraction: float, mean_length: float,
               weight: np.ndarray | None = None) -> np.ndarray:
    """Samples lost in bursts of geometric length.

    Parameters
    ----------
    rng : numpy.random.Generator
    n : int
        Samples.
    fraction : float
        Expected fraction of samples lost where ``weight`` is 1.
    mean_length : float
        Mean burst length, samples (>= 1).
    weight : ndarray, shape (n,), optional
        Per-sample multiplier of the burst start probability.

    Returns
    -------
    ndarray of bool, shape (n,)
        ``True`` where the sample is lost.
    """
    mean_length = max(float(mean_length), 1.0)
    p = np.full(n, fraction / mean_length)
    if weight is not None:
        p = p * np.asarray(weight, dtype=float)
    starts = np.flatnonzero(rng.random(n) < np.clip(p, 0.0, 1.0))
    lengths = rng.geometric(1.0 / mean_length, size=starts.size)
    diff = np.zeros(n + 1, dtype=np.int64)
    np.add.at(diff, starts, 1)
    np.add.at(diff, np.minimum(starts + lengths, n), -1)
    return np.cumsum(diff[:-1]) > 0


def forward_fill_index(repeat: np.ndarray) -> np.ndarray:
    """Index of the last sample not flagged, for each sample.

    Parameters
    ----------
    repeat : ndarray of bool, shape (T,)
        ``True`` where a sample repeats its predecessor (``repeat[0]`` is ignored).

    Returns
    -------
    ndarray of int, shape (T,)
    """
    idx = np.arange(repeat.shape[0])
    src = np.where(repeat, 0, idx)
    if src.size:
        src[0] = 0
    return np.maximum.accumulate(src)
