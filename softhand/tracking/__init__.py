"""Tracked hands: ``TrackedHand`` (21 joints in metres) from OpenXR, Leap Motion and MediaPipe, the
recordings' readers (``read_tracking``: one module per tracker, ``leap``, ``openxr``, ``mediapipe``, in the registry ``FORMATS``) and resampling to the simulator's step."""

from softhand.tracking.recordings import FORMATS, TRACKING_FORMATS, read_tracking
from softhand.tracking.resampling import resample
from softhand.tracking.tracked_hand import TrackedHand

__all__ = ["FORMATS", "TRACKING_FORMATS", "TrackedHand", "read_tracking", "resample"]
