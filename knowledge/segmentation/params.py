"""The parameters of action segmentation (:class:`SegmentationParams`)."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from knowledge.errors import ConfigurationError

__all__ = ["HOLD_TESTS", "SegmentationParams", "resolve_params"]

#: The hold tests of :func:`~knowledge.segmentation.hands.segment_by_hands`.
HOLD_TESTS = ("rigid", "radius")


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
    standing_tolerance_m : float
        ``motion`` with scene surfaces: the object stands on a surface when its
        tracked point is as high above it as at the action's start rest, within
        this (raised to ``rest_noise_factor`` times the tracker's noise of that
        height); two motions with no standing sample between them are one
        action (it rested in mid-air, held). Metres. Default 0.005 m (the
        paper's contact tolerance of the pushed/lifted test).
    hold_test : {"rigid", "radius"}
        How :func:`~knowledge.segmentation.hands.segment_by_hands` decides that
        a hand holds the object: ``"rigid"`` (default), the hand and the object
        move together rigidly (the ``hold_*`` parameters below); ``"radius"``,
        the earlier test, the hand within ``hand_radius_m`` of the object's
        marker and moving with it (the ``hand_*`` parameters).
    hold_window_s : float
        ``rigid``: the window over which the hand's offset in the object's frame
        must stay constant while the object moves, seconds. Default 0.5 s.
    hold_offset_ratio : float
        ``rigid``: the offset may change by ``hold_offset_ratio * |Δp| +
        hold_offset_floor_m`` over the window, ``|Δp|`` the object's
        displacement over it (a hand not holding it changes its offset by about
        ``|Δp|``; wrist flexion and orientation noise change it by a fraction).
        Dimensionless. Default 0.3.
    hold_offset_floor_m : float
        ``rigid``: absolute slack of that test, metres (tracker noise of both
        bodies, orientation noise times the 0.1-0.3 m lever of the marker
        offset, a wrist-band marker moving with the wrist). Default 0.03 m.
    hold_evidence_m : float
        ``rigid``: a hold needs evidence -- within it the object moved at least
        this far while the hand's offset in its frame changed by at most
        ``hold_evidence_ratio`` times that. Metres. Default 0.1 m.
    hold_evidence_ratio : float
        ``rigid``: see ``hold_evidence_m`` (a hand merely near the object
        changes its offset by about the object's displacement, a ratio of 1;
        half of 0.1 m leaves room for 5 cm of noise and wrist flexion).
        Dimensionless. Default 0.5.
    hold_step_s : float
        ``rigid``: the tests are evaluated every this many seconds (each sample
        takes the answer of the nearest evaluation; the averages use every
        sample). Default 0.1 s.
    max_hold_distance_m : float
        ``rigid``: sanity bound on the (smoothed) distance of the hand's marker
        from the object's marker while holding, metres. Not the decision. Default 0.4 m.
    max_hand_dropout_s : float
        ``rigid``: gaps of a hand's samples up to this are interpolated over
        (0.5 s of lost frames is a 0.52 s gap at 50 Hz); a hold ends at a longer
        one. Seconds. Default 0.6 s.
    hand_accel_mps2 : float
        ``rigid``: the largest acceleration of a hand, m/s^2: a hand
        interpolated over a gap of ``g`` seconds of its samples is off by up to
        ``hand_accel_mps2 * g**2 / 8``, and the offset test's tolerance grows by
        that near the gap. Default 3 m/s^2.
    hand_radius_m : float
        ``radius``: a hand holds the object only while the (smoothed) hand-object
        distance is below this, metres. Default 0.15 m.
    hand_comove_ratio : float
        ``radius``: a hand moves with the object while ``|v_hand - v_object| <=
        hand_comove_ratio * |v_object| + hand_comove_floor_mps``. Dimensionless.
        Default 0.6.
    hand_comove_floor_mps : float
        ``radius``: absolute slack of that test, m/s (covers tracker noise and a
        hand resting at a resting object). Default 0.05 m/s.
    max_idle_hold_s : float
        A hold is trimmed to at most this long before the object first moves and
        after it last moves (a hand resting at an object long before picking it
        up does not start the action). Seconds. Default 0.5 s.
    put_down_rest_s : float
        ``hands`` with scene surfaces: an object held, then resting this long
        and standing as it stood before (put down), ends its action even
        while a hand stays at it; moving it again is a new action
        (:func:`~knowledge.segmentation.hands.put_down_pieces`). The motion
        method's ``min_rest_s``; 0: actions end only where the hands let go
        (the paper's rule). Seconds. Default 0.8 s.

    Raises
    ------
    ConfigurationError
        On construction, for a value that is not a finite number >= 0, a
        ``smooth_window_s``, ``max_dropout_s`` or ``hold_window_s`` of 0,
        ``speed_off_mps > speed_on_mps``, an unknown ``hold_test``, or a
        ``hold_offset_ratio`` of 1 or more.

    Notes
    -----
    The ``hold_*`` values were chosen on generated kitchen-rig logs of seeds
    100-104 (see ``tests/test_rigs.py``); seeds 200-209 were held out.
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
    standing_tolerance_m: float = 0.005
    hold_test: str = "rigid"
    hold_window_s: float = 0.5
    hold_offset_ratio: float = 0.3
    hold_offset_floor_m: float = 0.05
    hold_evidence_m: float = 0.1
    hold_evidence_ratio: float = 0.5
    hold_step_s: float = 0.1
    max_hold_distance_m: float = 0.4
    max_hand_dropout_s: float = 0.8
    hand_accel_mps2: float = 3.0
    hand_radius_m: float = 0.15
    hand_comove_ratio: float = 0.6
    hand_comove_floor_mps: float = 0.05
    max_idle_hold_s: float = 0.5
    put_down_rest_s: float = 0.8

    def __post_init__(self):
        if self.hold_test not in HOLD_TESTS:
            raise ConfigurationError(
                f"segmentation parameter hold_test: expected one of {HOLD_TESTS}, got {self.hold_test!r}"
            )
        for f in fields(self):
            if f.name == "hold_test":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigurationError(
                    f"segmentation parameter {f.name}: expected a number, got {value!r}"
                )
            if not np.isfinite(value) or value < 0:
                raise ConfigurationError(
                    f"segmentation parameter {f.name}: expected a finite number >= 0, got {value!r}"
                )
        for name in ("smooth_window_s", "max_dropout_s", "hold_window_s"):
            if getattr(self, name) <= 0:
                raise ConfigurationError(
                    f"segmentation parameter {name}: expected a number > 0, got {getattr(self, name)!r}"
                )
        if self.hold_offset_ratio >= 1:
            raise ConfigurationError(
                f"segmentation parameter hold_offset_ratio: expected a number < 1, got "
                f"{self.hold_offset_ratio!r}"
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
