"""ARKit's 52 face shapes as bone poses of the rig (issue 11).

The names are Apple's ``ARFaceAnchor.BlendShapeLocation`` names, in Apple's order; capture
apps (Live Link Face, MediaPipe's face blendshapes) emit one weight per name per frame.
"""

from __future__ import annotations

#: Apple's 52 ARKit blendshape names, in ARKit's order.
ARKIT_NAMES: tuple[str, ...] = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft",
    "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight",
    "eyeSquintRight", "eyeWideRight",
    "jawForward", "jawLeft", "jawRight", "jawOpen",
    "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight",
    "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight",
    "mouthUpperUpLeft", "mouthUpperUpRight",
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight",
    "noseSneerLeft", "noseSneerRight",
    "tongueOut",
)  # fmt: skip
assert len(ARKIT_NAMES) == 52 and len(set(ARKIT_NAMES)) == 52


def arkit_name(name: str) -> str | None:
    """The ARKit name for a capture column or shape name, or None.

    Matches case-insensitively on the first letter (Live Link Face writes ``EyeBlinkLeft``) and
    accepts the ``_L``/``_R`` spelling (``eyeBlink_L`` → ``eyeBlinkLeft``).

    Examples
    --------
    >>> arkit_name("EyeBlinkLeft"), arkit_name("mouthSmile_R"), arkit_name("HeadYaw")
    ('eyeBlinkLeft', 'mouthSmileRight', None)
    """
    s = str(name).strip()
    if s.endswith("_L"):
        s = s[:-2] + "Left"
    elif s.endswith("_R"):
        s = s[:-2] + "Right"
    return _LOWER.get(s.lower())


_LOWER = {n.lower(): n for n in ARKIT_NAMES}
