"""The simulated hand: its anthropometric skeleton, kinematics, skin surface and tetrahedral mesh, and
the shipped and built hand files (``Hand``, ``load_hand``, ``build_hand``)."""

from softhand.hand.model import FORMAT_VERSION, RESOLUTIONS, SIDES, Hand, build_hand, load_hand, mirror_hand

__all__ = ["FORMAT_VERSION", "RESOLUTIONS", "SIDES", "Hand", "build_hand", "load_hand", "mirror_hand"]
