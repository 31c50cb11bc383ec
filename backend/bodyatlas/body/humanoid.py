"""Humanoid bone map: Anny's skeleton bones -> Unity Humanoid and Mixamo bone names.

Unity's Avatar (Humanoid rig) and Mixamo-rigged animations retarget by these names. Each
entry maps a target bone to the Anny bone whose head is that joint; Anny's twist/helper
bones (upperleg02, lowerleg02, shoulder01, upperarm02, lowerarm02, metacarpals, pelvis.L/R,
spine04/02, neck02/03, toes but the big toe) stay unmapped and follow their parents.
Every mapped bone is a descendant of its mapped Unity parent (Unity's validity rule).
"""

from __future__ import annotations

_CORE = {  # Unity Humanoid -> (Anny, Mixamo)
    "Hips": ("root", "Hips"),
    "Spine": ("spine05", "Spine"),
    "Chest": ("spine03", "Spine1"),
    "UpperChest": ("spine01", "Spine2"),
    "Neck": ("neck01", "Neck"),
    "Head": ("head", "Head"),
}
_SIDED = {  # Unity Humanoid (without Left/Right) -> (Anny without .L/.R, Mixamo without Left/Right)
    "UpperLeg": ("upperleg01", "UpLeg"),
    "LowerLeg": ("lowerleg01", "Leg"),
    "Foot": ("foot", "Foot"),
    "Toes": ("toe1-1", "ToeBase"),
    "Shoulder": ("clavicle", "Shoulder"),
    "UpperArm": ("upperarm01", "Arm"),
    "LowerArm": ("lowerarm01", "ForeArm"),
    "Hand": ("wrist", "Hand"),
    "Eye": ("eye", "Eye"),
}
_FINGERS = {"Thumb": ("finger1", "Thumb"), "Index": ("finger2", "Index"), "Middle": ("finger3", "Middle"),
            "Ring": ("finger4", "Ring"), "Little": ("finger5", "Pinky")}
_PHALANGES = ("Proximal", "Intermediate", "Distal")


def _entries() -> list[tuple[str, str, str]]:
    out = [(u, a, m) for u, (a, m) in _CORE.items()]
    for side, s in (("Left", "L"), ("Right", "R")):
        out += [(f"{side}{u}", f"{a}.{s}", f"{side}{m}") for u, (a, m) in _SIDED.items()]
        for u, (a, m) in _FINGERS.items():
            out += [(f"{side}{u}{p}", f"{a}-{k + 1}.{s}", f"{side}Hand{m}{k + 1}") for k, p in enumerate(_PHALANGES)]
    return out


def humanoid_bone_map() -> dict:
    """{"unity": {Unity Humanoid bone: Anny bone}, "mixamo": {"mixamorig:<name>": Anny bone}, ...}."""
    entries = _entries()
    return {
        "skeleton": "anny (MakeHuman default skeleton, 104 bones)",
        "unity": {u: a for u, a, _ in entries},
        "mixamo": {f"mixamorig:{m}": a for _, a, m in entries},
        "notes": "Left = the body's own left (+X in the GLB, which faces +Z). Unity's required bones are all "
                 "mapped; unmapped Anny bones (twists, metacarpals, other toes) follow their parents.",
    }
