"""softhand: tracked hands retargeted onto a simulated soft hand, on NVIDIA Warp (CPU and CUDA).

SI units throughout (metres, kilograms, seconds, radians), +Y up. The subpackages follow the data flow:
``tracking`` -> ``retarget`` -> ``sim`` -> ``io``, on the ``hand`` model; ``study`` (the paper's study
in simulation) builds on them and is not imported here.

Importing softhand lowers Warp's log level from its default (INFO) to WARNING, so that Warp's banner
and module-load lines stay out of a program's output; set ``warp.config.log_level = warp.LOG_INFO``
after the import to see them.
"""

import warp as _wp

if _wp.config.log_level == _wp.LOG_INFO:
    _wp.config.log_level = _wp.LOG_WARNING

from softhand.hand import FORMAT_VERSION, RESOLUTIONS, Hand, build_hand, load_hand, mirror_hand
from softhand.io import UsdRecorder, render_stage, render_to_png, render_video
from softhand.retarget import Retargeter
from softhand.sim import Box, Capsule, Control, Material, MeshObject, Simulator, SolverSettings, Sphere, State
from softhand.tracking import TrackedHand, read_tracking, resample

__all__ = ["FORMAT_VERSION", "RESOLUTIONS", "Hand", "build_hand", "load_hand", "mirror_hand"]
__all__ += ["Retargeter", "TrackedHand", "read_tracking", "resample"]
__all__ += ["Control", "Material", "Simulator", "SolverSettings", "State", "UsdRecorder"]
__all__ += ["Box", "Capsule", "MeshObject", "Sphere"]
__all__ += ["render_stage", "render_to_png", "render_video"]
__version__ = "0.1.0"
