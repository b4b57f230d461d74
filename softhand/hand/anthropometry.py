"""Hand proportions as fractions of hand length, and the rest-pose skeleton geometry they give.

Hand length ``L`` is the distance from the wrist crease to the middle fingertip. Every length below is a
fraction of ``L``, so one set of proportions gives a hand of any size.

Phalanx lengths (joint centre to joint centre, the distal one to the skin tip) are the segment-length
coefficients of Buchholz, Armstrong & Goldstein, "Anthropometric data for describing the kinematics of the
human hand", Ergonomics 35(3), 1992 (Table 2). The placement of the knuckles across the palm, the rest
splay of the fingers, the thumb's rest direction and the skin radii are set here to match adult hand
breadth (~0.45 L across the metacarpal heads) and finger breadths (~0.09–0.11 L at the proximal phalanx).

Rest-pose frame (right hand): the wrist crease centre is the origin, fingers point along -Z, the back of
the hand faces +Y (palm down) and the thumb is on the -X side. A left hand is the mirror image x -> -x.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FINGERS = ("index", "middle", "pinky", "ring")
"""The four long fingers in MANO bone order."""

TIP_ORDER = ("thumb", "index", "middle", "ring", "pinky")
"""The order of fingertips everywhere in softhand."""


@dataclass(frozen=True)
class FingerProportions:
    """One long finger, every length a fraction of hand length.

    Attributes:
        mcp: (lateral x, depth y, distance from wrist crease along the hand) of the MCP joint centre.
        splay_deg: rest direction of the finger in the palm plane, degrees from -Z toward +X (ulnar).
        phalanges: proximal, middle, distal lengths (the distal one to the skin tip).
        radii: skin radius at the MCP, PIP, DIP joints and at the tip.
    """

    mcp: tuple[float, float, float]
    splay_deg: float
    phalanges: tuple[float, float, float]
    radii: tuple[float, float, float, float]


@dataclass(frozen=True)
class ThumbProportions:
    """The thumb: CMC joint, three bones (metacarpal, proximal, distal) and their rest directions.

    Attributes:
        cmc: position of the CMC joint centre (x, y, distance from wrist crease), fractions of L.
        segments: metacarpal, proximal, distal lengths (the distal one to the skin tip).
        directions: rest direction of each segment as (radial angle from -Z toward -X, palmar tilt
            toward -Y), degrees.
        pronation_deg: rotation of the thumbnail normal from the back of the hand (+Y) toward the radial
            side (-X), degrees; it sets the thumb's flexion axes.
        radii: skin radius at CMC, MCP, IP joints and at the tip.
    """

    cmc: tuple[float, float, float]
    segments: tuple[float, float, float]
    directions: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    pronation_deg: float
    radii: tuple[float, float, float, float]


@dataclass(frozen=True)
class PalmProportions:
    """The palm as a rounded slab plus the wrist and the thenar pad (fractions of L).

    Attributes:
        half_thickness: half the palm's dorsal-palmar thickness.
        rounding: edge rounding radius of the palm slab.
        radial_edge, ulnar_edge: x of the palm's thumb-side and little-finger-side edges.
        proximal_edge: distance from the wrist crease where the slab starts.
        dorsal_offset: y of the slab's mid-plane (negative: more flesh on the palmar side).
        wrist_radius: radius of the rounded wrist end.
        thenar_radius: radius of the thenar eminence along the thumb metacarpal.
        thenar_palmar_offset: how far the thenar pad sits toward the palm (-Y).
        knuckle_filler: how far proximal of each MCP joint the palm's knuckle filler starts.
        blend: smooth-union radius that merges fingers, palm and thenar into one skin.
    """

    half_thickness: float = 0.058
    rounding: float = 0.05
    radial_edge: float = -0.165
    ulnar_edge: float = 0.255
    proximal_edge: float = 0.055
    dorsal_offset: float = -0.006
    wrist_radius: float = 0.058
    thenar_radius: float = 0.07
    thenar_palmar_offset: float = 0.022
    knuckle_filler: float = 0.12
    blend: float = 0.022


@dataclass(frozen=True)
class HandProportions:
    """All proportions of a hand; the default is an adult hand (Buchholz et al. 1992 phalanx lengths)."""

    fingers: dict[str, FingerProportions] = field(
        default_factory=lambda: {
            "index": FingerProportions((-0.108, 0.0, 0.430), -6.0, (0.265, 0.143, 0.097), (0.052, 0.047, 0.042, 0.037)),
            "middle": FingerProportions((0.0, 0.0, 0.445), 0.0, (0.277, 0.170, 0.108), (0.053, 0.048, 0.043, 0.038)),
            "ring": FingerProportions((0.104, 0.0, 0.425), 6.0, (0.259, 0.165, 0.107), (0.050, 0.046, 0.041, 0.036)),
            "pinky": FingerProportions((0.198, 0.0, 0.395), 12.0, (0.206, 0.117, 0.093), (0.045, 0.041, 0.037, 0.033)),
        }
    )
    thumb: ThumbProportions = ThumbProportions(
        cmc=(-0.090, -0.025, 0.080),
        segments=(0.251, 0.196, 0.158),
        directions=((42.0, 14.0), (36.0, 6.0), (32.0, 0.0)),
        pronation_deg=60.0,
        radii=(0.060, 0.058, 0.054, 0.045),
    )
    palm: PalmProportions = PalmProportions()


DEFAULT_PROPORTIONS = HandProportions()


@dataclass(frozen=True)
class Segment:
    """A tapered capsule of skin around one bone, in metres (rest pose, right hand)."""

    start: np.ndarray
    end: np.ndarray
    r_start: float
    r_end: float


def _finger_direction(splay_deg: float) -> np.ndarray:
    a = np.radians(splay_deg)
    return np.array([np.sin(a), 0.0, -np.cos(a)])


def _thumb_direction(radial_deg: float, palmar_deg: float) -> np.ndarray:
    a, b = np.radians(radial_deg), np.radians(palmar_deg)
    return np.array([-np.sin(a) * np.cos(b), -np.sin(b), -np.cos(a) * np.cos(b)])


@dataclass(frozen=True)
class RestGeometry:
    """Rest-pose skeleton geometry of a right hand of a given length (metres).

    Attributes:
        joint_positions: (16, 3) proximal joint centre of each bone in MANO order (the wrist bone's is
            the wrist crease centre, the origin).
        bone_ends: (16, 3) distal end of each bone's axis (the next joint; for a distal phalanx, the tip
            of the bone inside the flesh; for the palm, the middle finger's MCP).
        directions: (16, 3) unit rest direction of each bone.
        dorsal: (16, 3) unit normal of each bone's back side (nail side), perpendicular to its direction.
        radii: (16,) skin radius around each bone at its proximal joint.
        tips: (5, 3) design fingertip positions on the skin, thumb..pinky.
        segments: skin capsules of the 15 finger bones, in bone order 1..15.
    """

    joint_positions: np.ndarray
    bone_ends: np.ndarray
    directions: np.ndarray
    dorsal: np.ndarray
    radii: np.ndarray
    tips: np.ndarray
    segments: tuple[Segment, ...]


N_BONES = 16
"""Bones of a hand: the palm (with the wrist) and three per digit, MANO's skeleton."""
FINGER_BONE_START = {"index": 1, "middle": 4, "pinky": 7, "ring": 10, "thumb": 13}
"""Index of the first (most proximal) bone of each finger in MANO order."""

METACARPAL_BASE = 0.1
"""Distance of the metacarpal bases from the wrist crease, fraction of hand length."""


def palm_metacarpals(joint_positions: np.ndarray, length: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(base, head) of the four finger metacarpals, the bones inside the palm (rest pose, metres)."""
    out = []
    for finger in FINGERS:
        mcp = joint_positions[FINGER_BONE_START[finger]]
        out.append((np.array([mcp[0], 0.0, -METACARPAL_BASE * length]), mcp))
    return out


def rest_geometry(length: float, proportions: HandProportions = DEFAULT_PROPORTIONS) -> RestGeometry:
    """Rest-pose joint centres, bone axes and skin capsules of a right hand ``length`` metres long."""
    L = float(length)
    joints = np.zeros((N_BONES, 3))
    ends = np.zeros((N_BONES, 3))
    dirs = np.zeros((N_BONES, 3))
    dorsal = np.zeros((N_BONES, 3))
    radii = np.zeros(N_BONES)
    tips = np.zeros((5, 3))
    segments: list[Segment | None] = [None] * N_BONES

    def chain(first_bone: int, start: np.ndarray, seg_dirs, seg_lengths, seg_radii, nail) -> np.ndarray:
        p = start
        for k in range(3):
            b = first_bone + k
            d = seg_dirs[k]
            n = nail[k]
            q = p + seg_lengths[k] * L * d
            r0, r1 = seg_radii[k] * L, seg_radii[k + 1] * L
            # The distal phalanx's capsule ends one tip radius short of the skin tip.
            axis_end = q - r1 * d if k == 2 else q
            joints[b], ends[b], dirs[b], dorsal[b], radii[b] = p, axis_end, d, n, r0
            segments[b] = Segment(p.copy(), axis_end.copy(), r0, r1)
            p = q
        return p

    for name in FINGERS:
        f = proportions.fingers[name]
        mcp = np.array([f.mcp[0], f.mcp[1], -f.mcp[2]]) * L
        d = _finger_direction(f.splay_deg)
        up = np.array([0.0, 1.0, 0.0])
        tips[TIP_ORDER.index(name)] = chain(FINGER_BONE_START[name], mcp, [d] * 3, f.phalanges, f.radii, [up] * 3)

    t = proportions.thumb
    cmc = np.array([t.cmc[0], t.cmc[1], -t.cmc[2]]) * L
    tdirs = [_thumb_direction(*a) for a in t.directions]
    nails = []
    for d in tdirs:
        # The thumbnail normal: +Y rotated toward -X by the pronation angle, made perpendicular to the bone.
        p = np.radians(t.pronation_deg)
        n = np.array([-np.sin(p), np.cos(p), 0.0])
        n = n - n.dot(d) * d
        nails.append(n / np.linalg.norm(n))
    tips[0] = chain(FINGER_BONE_START["thumb"], cmc, tdirs, t.segments, t.radii, nails)

    joints[0] = 0.0
    ends[0] = joints[FINGER_BONE_START["middle"]]
    dirs[0] = np.array([0.0, 0.0, -1.0])
    dorsal[0] = np.array([0.0, 1.0, 0.0])
    radii[0] = proportions.palm.half_thickness * L
    return RestGeometry(joints, ends, dirs, dorsal, radii, tips, tuple(segments[1:]))
