"""softhand: tracked hands retargeted onto a simulated soft hand, on NVIDIA Warp (CPU and CUDA).

SI units throughout (metres, kilograms, seconds, radians), +Y up. See DESIGN.md for the data flow.

Importing softhand lowers Warp's log level from its default (INFO) to WARNING, so that Warp's banner
and module-load lines stay out of a program's output; set ``warp.config.log_level = warp.LOG_INFO``
after the import to see them.
"""

import warp as _wp

if _wp.config.log_level == _wp.LOG_INFO:
    _wp.config.log_level = _wp.LOG_WARNING

from .demo import run_demo
from .experiment import run_experiment
from .hand import FORMAT_VERSION, RESOLUTIONS, Hand, build_hand, load_hand, mirror_hand
from .objects import Box, Capsule, MeshObject, Sphere
from .render import render_stage, render_to_png, render_video
from .resampling import resample
from .retarget import Retargeter
from .scenario import PickAndDropTask, SyntheticUser, make_task, make_user
from .sim_model import Material
from .simulator import Simulator
from .solver import SolverSettings
from .state import State
from .tracking import TrackedHand, read_tracking
from .trial import TrialResult, run_trial
from .usd import UsdRecorder

__all__ = ["FORMAT_VERSION", "RESOLUTIONS", "Hand", "build_hand", "load_hand", "mirror_hand"]
__all__ += ["Retargeter", "TrackedHand", "read_tracking", "resample"]
__all__ += ["Material", "Simulator", "SolverSettings", "State", "UsdRecorder"]
__all__ += ["Box", "Capsule", "MeshObject", "Sphere"]
__all__ += ["render_stage", "render_to_png", "render_video"]
__all__ += ["PickAndDropTask", "SyntheticUser", "TrialResult", "make_task", "make_user", "run_demo", "run_trial"]
__all__ += ["run_experiment"]
__version__ = "0.1.0"
