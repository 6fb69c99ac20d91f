"""The parameters of action segmentation (:class:`SegmentationParams`)."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from knowledge.errors import ConfigurationError

__all__ = ["SegmentationParams", "resolve_params"]


@dataclass(frozen=True)
class SegmentationParams:
    """Parameters of action segmentation; the defaults are the ``default`` preset.

    Attributes
    ----------
    min_excursion_m : float
        Fewest metres the object must get away from its start position during
        the action (``max |p(t) - p(start)|``, on smoothed positions); below it
        the object was only held or jiggled in place. Default 0.05 m.
    min_duration_s : float
        Shortest action, seconds (first to last sample). Default 0.3 s.
    max_flag_gap_s : float
        Gaps in a held mask (the grasp flag, or a hand's hold) shorter than this,
        measured from the last held sample to the next, are bridged (a
        flickering flag). Seconds. Default 0.2 s.
    smooth_window_s : float
        Width of the centred moving average applied to positions before
        differentiating, and the time lag of the velocity difference, seconds.
        With the default 0.3 s, 1 mm noise at 50 Hz leaves ~1 mm/s of speed
        noise and 8 mm noise at 30 Hz ~13 mm/s. Default 0.3 s.
    speed_on_mps : float
        A motion bout must reach this smoothed speed somewhere, m/s. Default 0.08.
    speed_off_mps : float
        A motion bout is a run of samples whose smoothed speed exceeds this, m/s
        (hysteresis: ``speed_off_mps <= speed_on_mps``). Default 0.02.
    rest_speed_mps : float
        Smoothed speed at or below which the object is at rest, m/s; bouts are
        extended back / forward to the last / first sample at rest. On noisy data
        the level is raised to ``rest_noise_factor`` times the mean speed over the
        rest next to the bout (at most ``speed_off_mps``). Default 0.005 m/s.
    rest_noise_factor : float
        See ``rest_speed_mps``. Dimensionless. Default 3.
    rest_window_s : float
        Length of the rest before (after) a bout over which the tracker's speed
        noise is measured, seconds. Default 0.5 s.
    min_rest_s : float
        Motion bouts separated by a rest shorter than this are one action (a human
        hesitating mid-transport). Seconds. Default 0.8 s.
    max_dropout_s : float
        Time gaps between consecutive samples up to this are bridged (the real dt
        is used); longer gaps split the trajectory. Seconds. Default 0.5 s.
    hand_radius_m : float
        A hand holds the object only while the (smoothed) hand-object distance is
        below this, metres. Default 0.15 m.
    hand_comove_ratio : float
        A hand moves with the object while ``|v_hand - v_object| <=
        hand_comove_ratio * |v_object| + hand_comove_floor_mps``. Dimensionless.
        Default 0.6.
    hand_comove_floor_mps : float
        Absolute slack of that test, m/s (covers tracker noise and a hand resting
        at a resting object). Default 0.05 m/s.
    max_idle_hold_s : float
        A hold is trimmed to at most this long before the object first moves and
        after it last moves (a hand resting at an object long before picking it
        up does not start the action). Seconds. Default 0.5 s.

    Raises
    ------
    ConfigurationError
        On construction, for a value that is not a finite number >= 0, a
        ``smooth_window_s`` or ``max_dropout_s`` of 0, or ``speed_off_mps >
        speed_on_mps``.
    """

    min_excursion_m: float = 0.05
    min_duration_s: float = 0.3
    max_flag_gap_s: float = 0.2
    smooth_window_s: float = 0.3
    speed_on_mps: float = 0.08
    speed_off_mps: float = 0.02
    rest_speed_mps: float = 0.005
    rest_noise_factor: float = 3.0
    rest_window_s: float = 0.5
    min_rest_s: float = 0.8
    max_dropout_s: float = 0.5
    hand_radius_m: float = 0.15
    hand_comove_ratio: float = 0.6
    hand_comove_floor_mps: float = 0.05
    max_idle_hold_s: float = 0.5

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigurationError(
                    f"segmentation parameter {f.name}: expected a number, got {value!r}"
                )
            if not np.isfinite(value) or value < 0:
                raise ConfigurationError(
                    f"segmentation parameter {f.name}: expected a finite number >= 0, got {value!r}"
                )
        for name in ("smooth_window_s", "max_dropout_s"):
            if getattr(self, name) <= 0:
                raise ConfigurationError(
                    f"segmentation parameter {name}: expected a number > 0, got {getattr(self, name)!r}"
                )
        if self.speed_off_mps > self.speed_on_mps:
            raise ConfigurationError(
                f"segmentation: expected speed_off_mps <= speed_on_mps (hysteresis), got "
                f"speed_off_mps={self.speed_off_mps!r} > speed_on_mps={self.speed_on_mps!r}"
            )


_DEFAULT = SegmentationParams()


def resolve_params(params: SegmentationParams | None) -> SegmentationParams:
    """The parameters a segmenter was given, or the defaults for ``None``.

    Raises
    ------
    ConfigurationError
        If ``params`` is neither ``None`` nor a :class:`SegmentationParams`.
    """
    if params is None:
        return _DEFAULT
    if not isinstance(params, SegmentationParams):
        raise ConfigurationError(
            f"segmentation: expected SegmentationParams, got {type(params).__name__}"
        )
    return params
