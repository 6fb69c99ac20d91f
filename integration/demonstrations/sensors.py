"""Sensor models: what a marker-based IR tracker and a stereo camera make of the true poses.

Both take true poses sampled at the sensor's frame times and return the
reported poses plus a mask of the frames that were delivered. Reported
quaternions are canonical (``qw >= 0``), as a conversion from rotation
matrices gives them, so their sign may flip between samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from integration.demonstrations.signals import burst_mask, colored_noise, forward_fill_index
from knowledge.trajectories.quaternion import multiply

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class Observation:
    """A sensor's output over the frame times it was given.

    Attributes
    ----------
    position : ndarray, shape (T, 3)
        Reported positions, world, m (rows of lost frames hold the true value).
    orientation : ndarray, shape (T, 4)
        Reported rotations, xyzw, ``qw >= 0``.
    delivered : ndarray of bool, shape (T,)
        ``False`` for frames the sensor lost.
    """

    position: np.ndarray
    orientation: np.ndarray
    delivered: np.ndarray


@dataclass(frozen=True)
class TrackingSensor:
    """A marker-based IR tracking system (ART-like), one rigid-body target.

    Per recording the noise levels and glitch rates are drawn from the ranges.

    Attributes
    ----------
    rate_hz : float
    position_sigma : (float, float)
        Per-axis white position noise, m (0.15-0.3 mm: 0.25-0.5 mm RMS in 3-D).
    rotation_sigma_deg : (float, float)
        Per-axis white rotation noise, degrees (0.1-0.3 degrees in total).
    repeat_fraction : (float, float)
        Fraction of frames that repeat the previous frame exactly.
    drop_fraction : (float, float)
        Fraction of frames lost; lost frames come in bursts.
    drop_burst : float
        Mean burst length, frames.
    held_noise_gain, held_drop_gain : float
        Noise and loss multipliers while a hand is at the target (partial occlusion).
    """

    rate_hz: float = 50.0
    position_sigma: tuple[float, float] = (0.15e-3, 0.3e-3)
    rotation_sigma_deg: tuple[float, float] = (0.06, 0.17)
    repeat_fraction: tuple[float, float] = (0.01, 0.03)
    drop_fraction: tuple[float, float] = (0.005, 0.015)
    drop_burst: float = 1.8
    held_noise_gain: float = 1.4
    held_drop_gain: float = 2.0

    def observe(self, rng: np.random.Generator, position: np.ndarray, orientation: np.ndarray,
                held: np.ndarray) -> Observation:
        """Apply noise, repeated frames and lost frames.

        Parameters
        ----------
        rng : numpy.random.Generator
        position : ndarray, shape (T, 3)
            True target positions, m.
        orientation : ndarray, shape (T, 4)
            True target rotations, xyzw.
        held : ndarray of bool, shape (T,)
            Whether a hand holds the object at each frame.

        Returns
        -------
        Observation
        """
        n = position.shape[0]
        gain = np.where(held, self.held_noise_gain, 1.0)[:, None]
        sp = rng.uniform(*self.position_sigma)
        sr = rng.uniform(*self.rotation_sigma_deg) * _DEG
        pos = position + rng.normal(0.0, sp, (n, 3)) * gain
        quat = multiply(Rotation.from_rotvec(rng.normal(0.0, sr, (n, 3)) * gain).as_quat(), orientation)
        src = forward_fill_index(rng.random(n) < rng.uniform(*self.repeat_fraction))
        pos, quat = pos[src], quat[src]
        lost = burst_mask(rng, n, rng.uniform(*self.drop_fraction), self.drop_burst,
                          np.where(held, self.held_drop_gain, 1.0))
        return Observation(pos, Rotation.from_quat(quat).as_quat(canonical=True), ~lost)


@dataclass(frozen=True)
class StereoCamera:
    """A stereo camera on the robot, reporting object poses in the world frame.

    Position noise is anisotropic: along the viewing ray it is the stereo depth
    error ``sigma_z = r^2 sigma_d / (f B)``, across it ``sigma_x = r sigma_u / f``
    (``r`` the range). Part of the error is temporally correlated (the pose
    estimate locks onto the same features for a while). The hand occluding the
    object at grasp, while carrying and at release raises noise, biases the
    estimate (the visible part's centroid shifts) and makes frames drop out.
    A fixed extrinsic calibration error rotates and shifts everything the camera reports.

    Attributes
    ----------
    position : ndarray, shape (3,)
        Optical centre, world, m.
    rate_hz : float
    focal_px : float
        Focal length, pixels (640 x 480 images, ~50 degree field of view).
    baseline : float
        Stereo baseline, m.
    disparity_sigma_px : float
        Disparity error of the object's features, pixels.
    pixel_sigma_px : float
        Image-plane error of the object's centre, pixels.
    rotation_sigma_deg : (float, float)
        Orientation error about the viewing ray and about the two axes across it, degrees.
    correlated_fraction : float
        Share of the error variance that is correlated in time.
    correlation_time : float
        Its time constant, s.
    occlusion_gain : float
        Noise multiplier is ``1 + occlusion_gain * occlusion``.
    drop_fraction : (float, float)
        Frame loss fraction without and with full occlusion.
    drop_burst : float
        Mean burst length, frames.
    outlier_fraction : float
        Frames with a gross stereo mismatch (2-6 cm along the ray).
    jitter : float
        Standard deviation of the frame times about the nominal grid, s.
    calibration_rotation : ndarray, shape (4,)
        Extrinsic rotation error about the optical centre, xyzw.
    calibration_translation : ndarray, shape (3,)
        Extrinsic translation error, m.
    """

    position: np.ndarray
    rate_hz: float = 30.0
    focal_px: float = 700.0
    baseline: float = 0.09
    disparity_sigma_px: float = 0.3
    pixel_sigma_px: float = 1.0
    rotation_sigma_deg: tuple[float, float] = (0.8, 2.0)
    correlated_fraction: float = 0.4
    correlation_time: float = 0.3
    occlusion_gain: float = 1.5
    drop_fraction: tuple[float, float] = (0.004, 0.3)
    drop_burst: float = 3.0
    outlier_fraction: float = 0.002
    jitter: float = 0.001
    calibration_rotation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    calibration_translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def depth_sigma(self, distance: np.ndarray) -> np.ndarray:
        """Position error along the viewing ray at range ``distance`` (m), m."""
        return np.asarray(distance) ** 2 * self.disparity_sigma_px / (self.focal_px * self.baseline)

    def lateral_sigma(self, distance: np.ndarray) -> np.ndarray:
        """Position error across the viewing ray at range ``distance`` (m), m."""
        return np.asarray(distance) * self.pixel_sigma_px / self.focal_px

    def frame_times(self, rng: np.random.Generator, duration: float) -> np.ndarray:
        """Frame times from 0 over ``duration`` s: the nominal grid with jitter, shape (T,)."""
        n = int(np.floor(duration * self.rate_hz)) + 1
        t = np.arange(n) / self.rate_hz
        return t + np.clip(rng.normal(0.0, self.jitter, n), -3 * self.jitter, 3 * self.jitter)

    def _unit_noise(self, rng: np.random.Generator, n: int, dims: int) -> np.ndarray:
        c = self.correlated_fraction
        return (np.sqrt(1 - c) * rng.standard_normal((n, dims))
                + np.sqrt(c) * colored_noise(rng, n, 1.0 / self.rate_hz, self.correlation_time, dims))

    def observe(self, rng: np.random.Generator, position: np.ndarray, orientation: np.ndarray,
                occlusion: np.ndarray, occlusion_bias: np.ndarray) -> Observation:
        """Apply stereo noise, occlusion effects, outliers and the calibration error.

        Parameters
        ----------
        rng : numpy.random.Generator
        position : ndarray, shape (T, 3)
            True tracked-point positions, world, m.
        orientation : ndarray, shape (T, 4)
            True tracked-frame rotations, xyzw.
        occlusion : ndarray, shape (T,)
            How much of the object the hand hides, 0..1.
        occlusion_bias : ndarray, shape (3,)
            Position bias at full occlusion, world, m.

        Returns
        -------
        Observation
        """
        n = position.shape[0]
        occ = np.clip(np.asarray(occlusion, float), 0.0, 1.0)
        ray = position - self.position
        rng_m = np.linalg.norm(ray, axis=1)
        ray = ray / rng_m[:, None]
        e1 = np.cross(ray, [0.0, 0.0, 1.0])
        e1 /= np.linalg.norm(e1, axis=1)[:, None]
        e2 = np.cross(e1, ray)
        gain = 1.0 + self.occlusion_gain * occ
        u = self._unit_noise(rng, n, 3) * gain[:, None]
        pos = (position
               + ray * (self.depth_sigma(rng_m) * u[:, 0])[:, None]
               + e1 * (self.lateral_sigma(rng_m) * u[:, 1])[:, None]
               + e2 * (self.lateral_sigma(rng_m) * u[:, 2])[:, None]
               + occ[:, None] * np.asarray(occlusion_bias, float))
        s_in, s_out = (d * _DEG for d in self.rotation_sigma_deg)
        r = self._unit_noise(rng, n, 3) * gain[:, None]
        rotvec = ray * (s_in * r[:, 0])[:, None] + e1 * (s_out * r[:, 1])[:, None] + e2 * (s_out * r[:, 2])[:, None]
        outlier = rng.random(n) < self.outlier_fraction
        k = int(outlier.sum())
        if k:
            pos[outlier] += ray[outlier] * (rng.choice([-1.0, 1.0], k) * rng.uniform(0.02, 0.06, k))[:, None]
            rotvec[outlier] += rng.normal(0.0, 8.0 * _DEG, (k, 3))
        quat = multiply(Rotation.from_rotvec(rotvec).as_quat(), orientation)
        # extrinsic calibration error: the whole reported world is rotated about the camera
        calibration = Rotation.from_quat(self.calibration_rotation)
        pos = self.position + calibration.apply(pos - self.position) + self.calibration_translation
        quat = multiply(calibration.as_quat(), quat)
        lo, hi = self.drop_fraction
        lost = burst_mask(rng, n, 1.0, self.drop_burst, lo + (hi - lo) * occ**2)
        return Observation(pos, Rotation.from_quat(quat).as_quat(canonical=True), ~lost)
