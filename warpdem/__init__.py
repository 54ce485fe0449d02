"""warpdem: multi-sphere Hertz-Mindlin DEM on NVIDIA Warp, batched worlds, CPU and CUDA."""

from . import measure, scenarios
from .errors import CheckpointError, ContactCapacityError, SimulationError, WarpDemError
from .factory import Box, Disc, Factory, FactoryReport
from .materials import Interaction, Material
from .scene import Scene
from .shapes import MassProperties, MultiSphere, hollow_stem, tube_mass_properties
from .simulation import Simulation, default_device
from .state import WorldState
from .timestep import rayleigh_time_step
from .walls import Cylinder, Plane, Plate

__version__ = "0.1.0"

__all__ = [
    "Box",
    "CheckpointError",
    "Disc",
    "Factory",
    "FactoryReport",
    "ContactCapacityError",
    "Cylinder",
    "Interaction",
    "MassProperties",
    "Material",
    "MultiSphere",
    "Plane",
    "Plate",
    "Scene",
    "Simulation",
    "SimulationError",
    "WarpDemError",
    "WorldState",
    "default_device",
    "hollow_stem",
    "measure",
    "rayleigh_time_step",
    "scenarios",
    "tube_mass_properties",
]
