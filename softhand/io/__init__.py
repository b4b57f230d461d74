"""Output: USD recordings (``UsdRecorder``, streamed value clips, UsdSkel and UsdPhysics), ray-cast
pictures and videos of them (``render_to_png``, ``render_video``), and matplotlib previews."""

from softhand.io.render import render_stage, render_to_png, render_video
from softhand.io.usd import UsdRecorder, read_joint_transforms

__all__ = ["UsdRecorder", "read_joint_transforms", "render_stage", "render_to_png", "render_video"]
