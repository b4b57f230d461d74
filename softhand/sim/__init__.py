"""The simulation (§3.2): the static model of a hand and its objects, the dynamic ``State``, the
``Control`` (bone targets), the Newton solver of each implicit step, and the ``Simulator`` facade."""

from softhand.sim.control import Control
from softhand.sim.model import Material
from softhand.sim.objects import Box, Capsule, MeshObject, Sphere
from softhand.sim.simulator import Simulator
from softhand.sim.solver import SolverSettings
from softhand.sim.state import State

__all__ = ["Box", "Capsule", "Control", "Material", "MeshObject", "Simulator", "SolverSettings", "Sphere", "State"]
