"""Named parameter sets: the paper's own (``paper-tracking``, ``paper-vision``) and ``default``.

A :class:`Preset` gathers the parameters of every extraction step. The paper's
presets hold the values its Section III states; where the paper is silent the
value is marked "not stated" in :data:`PAPER_NOTES`. The ``default`` preset is
this project's improved method; each of its departures from the paper is
explained in the module that implements it.

Where the paper's method is batch. Every preset learns through the one
learning path (:mod:`knowledge.pipeline.learning`): Location Areas, acceleration
classes, Object Containers and the map are learned action by action, the same
for every command. One step of the paper's method needs the whole batch: its
rotation features are "normalized for each object with its maximum angle,
occurring in all movements of the object" (Section II-C-1b). The ``paper-*``
presets keep that (``OrientationParams.normalize_per_object``), and the batch is
the actions classified together: the recordings one ``analyze`` or ``replay``
reads (``knowledge.pipeline.analysis.rotation_sequences`` is the one place that
does it; ``evaluate`` fits the scale on each fold's training actions). So with a
``paper-*`` preset, replaying files together or one at a time can decide a
borderline rotation differently. ``default`` decides each action on its own
(gravity-relative tilt on a fixed scale), so it has no batch step. The paper
clusters Location Areas over all start and end points at once; every preset
here clusters them online with the same distance rule (the batch
``LocationAreaModel`` remains as a library estimator).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.features.acceleration import AccelerationParams
from knowledge.features.path_shape import PathParams
from knowledge.features.pickup import PickupParams
from knowledge.features.preprocessing import PreprocessingParams
from knowledge.features.support import SupportParams
from knowledge.segmentation import SegmentationParams
from knowledge.surprise.predictive import SurpriseParams
from knowledge.transfer.params import TransferParams


@dataclass(frozen=True)
class OrientationParams:
    """Rotation classification (Section II-C-1-b).

    Attributes
    ----------
    feature : {"axis-angles", "gravity-tilt"}
        ``axis-angles``: the paper's angles between current and initial body axes;
        ``gravity-tilt``: the change of the direction of gravity in the body frame
        (blind to turns about the vertical).
    normalize_per_object : bool
        Divide the features by each object's maximum angle (the paper).
    window_s, step_s : float
        Feature windows: 400 ms every 200 ms.
    n_symbols, n_neighbors, n_states, n_restarts, n_iter : int
        Codebook size (64), k of the k-NN symbol assignment (3), HMM states (10),
        EM restarts and iterations.
    emission_floor : float
        Share of a uniform distribution mixed into the HMM emissions after EM.
    random_state : int
        Seed of the EM restarts.
    smoothing_s : float
        ``gravity-tilt``: moving average over the (sign-aligned) orientations
        before the features, seconds; 0 = none.
    rest_window_s : float
        ``gravity-tilt``: the tilt is measured from the mean orientation over this
        much rest before the grasp (the first sample when there is none); 0 = the
        last sample before the grasp.
    tilt_deadband_deg : float
        ``gravity-tilt``: tilts up to this many degrees count as upright (sensor
        noise, the wobble of a carried object).
    codebook_resolution : float
        Feature resolution at which the codebook is clustered over distinct
        windows (see :class:`knowledge.rotation.classifier.RotationClassifier`); 0 clusters
        every window (the paper).
    """

    feature: str = "gravity-tilt"
    normalize_per_object: bool = False
    window_s: float = 0.4
    step_s: float = 0.2
    n_symbols: int = 64
    n_neighbors: int = 3
    n_states: int = 10
    n_restarts: int = 3
    n_iter: int = 100
    emission_floor: float = 1e-3
    random_state: int = 0
    smoothing_s: float = 0.0
    rest_window_s: float = 0.0
    codebook_resolution: float = 0.0
    tilt_deadband_deg: float = 0.0

    def __post_init__(self):
        if self.feature not in ("axis-angles", "gravity-tilt"):
            raise ConfigurationError(
                f"orientation feature must be 'axis-angles' or 'gravity-tilt', got {self.feature!r}"
            )

    def classifier_params(self) -> dict:
        """Keyword arguments of :class:`knowledge.rotation.classifier.RotationClassifier`."""
        return {
            "n_symbols": self.n_symbols,
            "n_neighbors": self.n_neighbors,
            "n_states": self.n_states,
            "n_restarts": self.n_restarts,
            "n_iter": self.n_iter,
            "emission_floor": self.emission_floor,
            "random_state": self.random_state,
            "resolution": self.codebook_resolution,
        }


@dataclass(frozen=True)
class LocationAreaParams:
    """Location Areas (Section II-C-2-a).

    Attributes
    ----------
    endpoint : {"sample", "rest"}
        ``sample``: the first and last sample of the (preprocessed) action, as the
        paper; ``rest``: the median resting position just before the grasp and just
        after the release (falls back to the action's first/last samples).
    rest_window_s : float
        Length of the rest used by ``endpoint="rest"``, seconds.
    project_to_support : bool
        Move each endpoint along the normal onto the scene surface it rests on,
        so that objects of different heights (the tracked point is on the
        object, not under it) placed at the same spot share one Location Area.
        Points on no known surface (a hand-over in mid-air) stay as they are.
    cluster_distance_m, fuse_distance_m, min_radius_m, assign_margin_m : float
        See :class:`knowledge.areas.batch.LocationAreaModel`.
    """

    endpoint: str = "rest"
    rest_window_s: float = 0.5
    project_to_support: bool = True
    cluster_distance_m: float = 0.15
    fuse_distance_m: float = 0.10
    min_radius_m: float = 0.04
    assign_margin_m: float = 0.05

    def __post_init__(self):
        if self.endpoint not in ("sample", "rest"):
            raise ConfigurationError(f"endpoint must be 'sample' or 'rest', got {self.endpoint!r}")

    def model_params(self) -> dict:
        """Keyword arguments of :class:`knowledge.areas.batch.LocationAreaModel`."""
        return {
            "cluster_distance_m": self.cluster_distance_m,
            "fuse_distance_m": self.fuse_distance_m,
            "min_radius_m": self.min_radius_m,
            "assign_margin_m": self.assign_margin_m,
        }


@dataclass(frozen=True)
class Preset:
    """All parameters of segmentation, extraction and classification."""

    name: str
    description: str
    preprocessing: PreprocessingParams = field(default_factory=PreprocessingParams)
    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    acceleration: AccelerationParams = field(default_factory=AccelerationParams)
    orientation: OrientationParams = field(default_factory=OrientationParams)
    support: SupportParams = field(default_factory=SupportParams)
    path: PathParams = field(default_factory=PathParams)
    pickup: PickupParams = field(default_factory=PickupParams)
    location_areas: LocationAreaParams = field(default_factory=LocationAreaParams)
    #: What the knowledge expects of an action and when it is surprised (:mod:`knowledge.surprise`).
    surprise: SurpriseParams = field(default_factory=SurpriseParams)
    #: How a similar scene's knowledge is matched and carried over (:mod:`knowledge.transfer`).
    transfer: TransferParams = field(default_factory=TransferParams)
    #: Name of the packaged rotation model used when nothing is trained in the run.
    rotation_model: str = "default"

    def with_changes(self, **groups) -> Preset:
        """A copy with whole parameter groups replaced (``preset.with_changes(path=...)``)."""
        return replace(self, **groups)


_PAPER_COMMON = dict(
    # "The end of the sequence is reached, when the hand and the object are not in
    # contact any more": no put-down ends a hold (default: put_down_rest_s 0.8 s)
    segmentation=SegmentationParams(put_down_rest_s=0.0),
    orientation=OrientationParams(feature="axis-angles", normalize_per_object=True),
    support=SupportParams(tolerance_m=0.005, smoothing_s=0.0, noise_factor=0.0, quantile=1.0,
                          rest_window_s=0.0),
    pickup=PickupParams(window=50, unit="samples", smoothing_s=0.0),
    location_areas=LocationAreaParams(endpoint="sample", project_to_support=False),
)

PAPER_TRACKING = Preset(
    name="paper-tracking",
    description="The paper's method with its tracking-data parameters (Section III-A).",
    preprocessing=PreprocessingParams(drop_repeated=True, min_step_m=0.0, smoothing_window=1.4,
                                      smoothing_unit="s", trim_samples=0),
    acceleration=AccelerationParams(window_s=0.008, smoothing_s=0.0),
    path=PathParams(window_s=4.8, step_s=2.4, ratio_factor=15.0, third_threshold=0.06),
    rotation_model="paper-tracking",
    **_PAPER_COMMON,
)

PAPER_VISION = Preset(
    name="paper-vision",
    description="The paper's method with its vision-data parameters (Section III-B).",
    preprocessing=PreprocessingParams(drop_repeated=True, min_step_m=1e-5, smoothing_window=140,
                                      smoothing_unit="samples", trim_samples=20),
    acceleration=AccelerationParams(window_s=0.016, smoothing_s=0.0),
    path=PathParams(window_s=4.8, step_s=2.4, ratio_factor=15.0, third_threshold=0.06),
    rotation_model="paper-vision",
    **_PAPER_COMMON,
)

DEFAULT = Preset(
    name="default",
    description=(
        "Improved method: gravity-relative tilt features, noise-aware contact test, "
        "the wander path test (strays from every smooth transport), rest-pose Location Area endpoints."
    ),
    preprocessing=PreprocessingParams(drop_repeated=True, smoothing_window=0.0),
    acceleration=AccelerationParams(window_s=0.15, smoothing_s=0.3),
    orientation=OrientationParams(feature="gravity-tilt", normalize_per_object=False,
                                  smoothing_s=0.2, rest_window_s=0.5,
                                  codebook_resolution=1 / 90, tilt_deadband_deg=15.0),
    support=SupportParams(),
    path=PathParams(window_s=4.8, step_s=2.4, ratio_factor=15.0, third_threshold=0.06,
                    smoothing_s=0.3, method="wander", wander_m=0.095, wander_noise_factor=3.0,
                    min_chord_m=0.05, pivot_max_m=0.25, pivot_smoothing_s=0.2, pivot_lag_s=0.1,
                    wander_step_s=0.1),
    pickup=PickupParams(window=1.0, unit="s", smoothing_s=0.3, onset_m=0.01),
    location_areas=LocationAreaParams(endpoint="rest"),
    rotation_model="default",
)

PRESETS: dict[str, Preset] = {p.name: p for p in (DEFAULT, PAPER_TRACKING, PAPER_VISION)}

#: Where the paper is silent or ambiguous, what the paper presets assume.
PAPER_NOTES = {
    "vision min_step": "the paper's 'minimal movement > 0.01/sample' has no unit; read as 0.01 mm",
    "PCA normalisation": "component magnitudes are standard deviations normalised to unit norm",
    "arbitrary decision": "an action is arbitrary when any of its PCA windows is",
    "rotation window feature": "mean angle of each body axis to its initial direction per window",
    "location area clustering": "algorithm not stated; the same distance-threshold clustering as default",
    "sequence end": "a hold ends when hand and object part, even after the object was put down "
                    "(put_down_rest_s 0)",
}


def get_preset(name: str) -> Preset:
    """The preset called ``name``.

    Raises
    ------
    UnknownNameError
        Naming the known presets.
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise UnknownNameError(
            f"unknown preset {name!r}; known presets: {', '.join(sorted(PRESETS))}"
        ) from None
