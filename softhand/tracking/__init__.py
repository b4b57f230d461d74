"""Tracked hands: ``TrackedHand`` (21 joints in metres) from OpenXR, Leap Motion and MediaPipe, the
recordings' readers (``read_tracking``) and resampling to the simulator's step."""

from softhand.tracking.resampling import resample
from softhand.tracking.tracked_hand import TRACKING_FORMATS, TrackedHand, read_tracking

__all__ = ["TRACKING_FORMATS", "TrackedHand", "read_tracking", "resample"]
