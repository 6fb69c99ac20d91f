"""Generated demonstrations: the paper's two recording protocols and a continuous log.

What the whole project is evaluated on, so it has to look like people and
sensors, not like the classifiers' assumptions. Everything is seeded
(``numpy.random.default_rng`` on ``[seed, protocol, object, sequence, stream]``)
and deterministic; human motion and sensor effects use separate streams, so
``ideal=True`` gives the very same motions without the sensor.

Protocols (paper, Section III)
------------------------------
* :func:`tracking_protocol` - Table I: milk carton, spoon, cup grasped at the
  handle, the same cup grasped at its side, vase; 18 sequences each (90), a
  marker-based IR tracker at 50 Hz whose target sits on top of the object with
  an arbitrary fixed rotation. Table (top 0.75 m, 1.6 x 1.0 m), a box on it
  (top 0.13 m above the table); ``table-start`` and ``corner`` 0.67 m apart.
* :func:`vision_protocol` - Table IV: four objects (the paper does not name
  them; stand-ins ``box``, ``bottle``, ``mug``, ``can``) x 10 rows (40); a
  30 Hz stereo camera on the robot 1.6 m high looking ~39 degrees down at a
  1.0 x 0.7 m table; places 0.12 m in from its corners, 1.2-1.6 m from the camera.
* :func:`continuous_log` - one person, two hands, ``n_objects`` objects moved
  between five places on a table and a shelf board, with held-in-place
  episodes that are not actions; optional grasp flags and tracked hands; a
  marker tracker (50 Hz) or, ``sensor="vision"``, a stereo camera (30 Hz).
  A :class:`RigProperties` (``rig=``; :data:`KITCHEN_RIG`) gives it a real
  rig's and kitchen's properties: hand markers 12-30 cm from the object's
  marker, hand-overs, relays, a second hand steadying, tools resting while
  held, hands passing by and bracing resting objects, hand dropouts up to
  0.5 s, duplicate CSV rows (:mod:`~integration.demonstrations.rig`).
  :mod:`~integration.demonstrations.scoring` scores found actions against
  its ground truth.

Human effects (per action, drawn from the seeded generator)
-----------------------------------------------------------
* Speed: grasp-to-release durations are log-normal (sigma 0.25) around a nominal
  per movement (line 5.0 s, push 6.6, curve 6.1, +2 s with rotation, arbitrary
  9.0 / 11.0 s), longer for longer moves (distance^0.3), times a per-object
  factor, truncated to 4.3-17.7 s: the range the paper reports (4.3-17.72 s,
  mean 7.45 s); ours average 7.35-7.85 s on tracking over seeds. Peak speeds 0.3-0.5 m/s (median).
* Velocity profile: one bell ``tau^a (1 - tau)^b`` per transport (minimum jerk
  is a = b = 2; Flash & Hogan 1985), broader for these slow deliberate moves
  (a 1.1-1.9), asymmetric with usually the longer deceleration (placing needs
  precision), with 5-20 % speed fluctuations (slow movements are chains of
  submovements). 30 % of actions hesitate: the hand slows to 3-15 % of its
  speed for 0.2-1 s mid-path. Pushes add stick-slip (15-40 % speed fluctuation).
* Path: lift to 2-15 cm above the higher support (per object), horizontal
  motion starting during the lift and ending during the set-down, smooth
  lateral deviations of 1-4 cm and vertical ones of 0.3-1.5 cm; curves bow
  5-25 cm to either side (with a second harmonic); pushes stay on the surface
  with 0.5-2.5 cm lateral wander, a bow up to 4 cm and <0.5 mm contact
  vibration; arbitrary movements wander smoothly in 3-D (10-30 cm sideways,
  8-25 cm up, 1-3 direction changes) and return.
* Grasp and release: 0.25-0.8 s of adjusting after the grasp and settling before
  the release (slides of up to 6 mm, 0.3-1.5 degree rocking, heading corrections
  up to 4 degrees) - the paper cuts 20 vision samples (0.67 s) at both ends for this.
* Physiological tremor while held: 8-12 Hz, 0.2-1 mm peak at the object
  (0.2-0.5 mm for the vase, up to 1 mm for the light spoon), ~0.1-0.4 degrees.
* Orientation: without rotation the object stays upright but wobbles by a peak
  1-3.5 degrees, and it is often turned about the vertical: lines 10-40 degrees
  in 40 % of cases, curves 15-60 degrees in 65 %, pushes 5-45 degrees by friction,
  plus mid-path yaw excursions. With rotation (pouring, inspecting) it is
  tilted about a horizontal axis by a peak 25-110 degrees (per object: vase
  25-70, milk 45-110), in one or two episodes of varying timing and length
  with a pouring wiggle, about the hand (so the tracked point swings), and is
  upright again before the set-down. Arbitrary movements with rotation tilt
  about a wandering axis. Lifted objects turn about the grasp point, pushed ones
  about their base.
* Per object (what spreads Table III's acceleration classes): vase 1.3 x slower
  with smoother profiles and lower lifts, spoon 0.8 x with abrupt profiles and
  the most tremor, the cup a little quicker at the handle than at the side.
* Placement: people aim at a place and miss by N(0, 1.5 cm) (tracking) or
  N(0, 2 cm) (vision) per axis; sequences chain, each starting where the last
  one left the object, heading included.

Sensor effects
--------------
* Tracker (ART-like, :class:`~integration.demonstrations.sensors.TrackingSensor`):
  white position noise 0.15-0.3 mm per axis (0.25-0.5 mm RMS), rotation noise
  0.1-0.3 degrees, both 1.4 x while a hand is at the target; 1-3 % of frames
  repeat the previous frame exactly (the paper deletes such samples); 0.5-1.5 %
  of frames lost in bursts (mean 1.8 frames, twice as often while held).
* Stereo camera (:class:`~integration.demonstrations.sensors.StereoCamera`,
  640 x 480 at 30 Hz as the paper's Marlin F-046C): f = 700 px, baseline 9 cm,
  0.3 px disparity error -> depth error r^2 * 4.8 mm/m^2 (7 mm at 1.2 m, 11 mm
  at 1.55 m) along the viewing ray, 1 px -> 1.7-2.2 mm across it; orientation
  error 0.8 degrees about the ray, 2 degrees across; 40 % of the error variance
  correlated over 0.3 s. The hand hides the object from 0.3-0.7 s before the
  grasp to as long after the release (70-95 % at grasp and release, 20-50 %
  while carrying): noise up to 2.4 x, a position bias of 3-12 mm, frames lost
  with probability up to ~27 % (bursts of 3). 0.2 % gross stereo mismatches
  (2-6 cm along the ray). Frame times jitter by 1 ms. A fixed extrinsic
  calibration error (0.15 degrees and 2 mm per axis) tilts the whole reported
  world slightly: the seen table is not exactly the scene's table.
* Both: the clock starts at an arbitrary offset (10-5000 s) per recording, and
  quaternions come canonical (``qw >= 0``), so their sign can flip between samples.

Not modelled: collisions (paths may clip the box edge; objects in the
continuous log never meet; a tool "resting in a bowl" pauses in mid-air),
marker swaps, motion blur, a second person.
"""

from integration.demonstrations.continuous import (
    CONTINUOUS_PLACES,
    HANDS,
    GroundTruthAction,
    HandEvent,
    continuous_log,
    continuous_log_events,
    continuous_log_scene,
)
from integration.demonstrations.protocols import (
    TABLE_I,
    TABLE_IV,
    Demonstration,
    Protocol,
    SequenceSpec,
    tracking_protocol,
    vision_camera,
    vision_protocol,
)
from integration.demonstrations.rig import CASES_RIG, KITCHEN_RIG, RigProperties

__all__ = [
    "CASES_RIG",
    "CONTINUOUS_PLACES",
    "HANDS",
    "KITCHEN_RIG",
    "TABLE_I",
    "TABLE_IV",
    "Demonstration",
    "GroundTruthAction",
    "HandEvent",
    "Protocol",
    "RigProperties",
    "SequenceSpec",
    "continuous_log",
    "continuous_log_events",
    "continuous_log_scene",
    "tracking_protocol",
    "vision_camera",
    "vision_protocol",
]
