"""The 33 grasp types of the GRASP taxonomy (Feix et al., ref. [17] of the paper).

T. Feix, J. Romero, H.-B. Schmiedmayer, A. M. Dollar and D. Kragic, "The GRASP
Taxonomy of Human Grasp Types", IEEE Transactions on Human-Machine Systems
46(1), 2016. The taxonomy arranges every grasp by

* type: ``power``, ``intermediate`` or ``precision``;
* opposition type: ``palm``, ``pad`` or ``side``;
* virtual finger 2 (VF2): the fingers opposing VF1 (1 = thumb .. 5 = little
  finger), e.g. ``"2-5"``;
* thumb position: ``abducted`` or ``adducted``.

Names are the taxonomy's, lower case, words joined by ``_`` (``"Sphere 4
Finger"`` -> ``sphere_4_finger``); ``number`` is the grasp's number in the paper.

Two public transcriptions of the taxonomy's table disagree on two entries; this
table takes VF2 ``"2-5"`` for ``extension_type`` (the other says ``"2-4"``) and
an adducted thumb for ``lateral_tripod`` (the other: abducted). Check them
against Fig. 4 of Feix et al. before relying on those two attributes.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

KINDS = ("power", "intermediate", "precision")
OPPOSITIONS = ("palm", "pad", "side")
THUMB_POSITIONS = ("abducted", "adducted")


@dataclass(frozen=True)
class GraspType:
    """One grasp type of the GRASP taxonomy.

    Attributes
    ----------
    number : int
        1..33, the grasp's number in Feix et al.
    name : str
        E.g. ``"medium_wrap"``.
    kind : {"power", "intermediate", "precision"}
    opposition : {"palm", "pad", "side"}
    virtual_finger_2 : str
        Fingers forming virtual finger 2, e.g. ``"2-5"`` (index to little finger).
    thumb : {"abducted", "adducted"}
    """

    number: int
    name: str
    kind: str
    opposition: str
    virtual_finger_2: str
    thumb: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields."""
        return {"number": self.number, "name": self.name, "kind": self.kind,
                "opposition": self.opposition, "virtual_finger_2": self.virtual_finger_2,
                "thumb": self.thumb}


_ROWS = (
    # number, name, type, opposition, VF2, thumb
    (1, "large_diameter", "power", "palm", "2-5", "abducted"),
    (2, "small_diameter", "power", "palm", "2-5", "abducted"),
    (3, "medium_wrap", "power", "palm", "2-5", "abducted"),
    (4, "adducted_thumb", "power", "palm", "2-5", "adducted"),
    (5, "light_tool", "power", "palm", "2-5", "adducted"),
    (6, "prismatic_4_finger", "precision", "pad", "2-5", "abducted"),
    (7, "prismatic_3_finger", "precision", "pad", "2-4", "abducted"),
    (8, "prismatic_2_finger", "precision", "pad", "2-3", "abducted"),
    (9, "palmar_pinch", "precision", "pad", "2", "abducted"),
    (10, "power_disk", "power", "palm", "2-5", "abducted"),
    (11, "power_sphere", "power", "palm", "2-5", "abducted"),
    (12, "precision_disk", "precision", "pad", "2-5", "abducted"),
    (13, "precision_sphere", "precision", "pad", "2-5", "abducted"),
    (14, "tripod", "precision", "pad", "2-3", "abducted"),
    (15, "fixed_hook", "power", "palm", "2-5", "adducted"),
    (16, "lateral", "intermediate", "side", "2", "adducted"),
    (17, "index_finger_extension", "power", "palm", "3-5", "adducted"),
    (18, "extension_type", "power", "pad", "2-5", "abducted"),
    (19, "distal_type", "power", "pad", "2-5", "abducted"),
    (20, "writing_tripod", "precision", "side", "3", "abducted"),
    (21, "tripod_variation", "intermediate", "side", "3-4", "abducted"),
    (22, "parallel_extension", "precision", "pad", "2-5", "adducted"),
    (23, "adduction_grip", "intermediate", "side", "2", "abducted"),
    (24, "tip_pinch", "precision", "pad", "2", "abducted"),
    (25, "lateral_tripod", "intermediate", "side", "3", "adducted"),
    (26, "sphere_4_finger", "power", "pad", "2-4", "abducted"),
    (27, "quadpod", "precision", "pad", "2-4", "abducted"),
    (28, "sphere_3_finger", "power", "pad", "2-3", "abducted"),
    (29, "stick", "intermediate", "side", "2", "adducted"),
    (30, "palmar", "power", "palm", "2-5", "adducted"),
    (31, "ring", "power", "pad", "2", "abducted"),
    (32, "ventral", "intermediate", "side", "2", "adducted"),
    (33, "inferior_pincer", "precision", "pad", "2", "abducted"),
)

#: Grasp type name -> :class:`GraspType`, in the taxonomy's numbering order.
GRASP_TAXONOMY: MappingProxyType[str, GraspType] = MappingProxyType(
    {row[1]: GraspType(*row) for row in _ROWS})

#: The 33 grasp type names, in the taxonomy's numbering order.
GRASP_TYPES: tuple[str, ...] = tuple(GRASP_TAXONOMY)
