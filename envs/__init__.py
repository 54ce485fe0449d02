"""Gymnasium environments: ``import envs`` registers ``warpdem/CylinderLift-v0``.

``gymnasium.make("warpdem/CylinderLift-v0", preset="tiny", device="cpu")`` gives the single env;
``gymnasium.make_vec("warpdem/CylinderLift-v0", num_envs=N, ...)`` the native batched vector env
that runs the N parameter sets as N worlds of one simulation.
"""

import gymnasium as gym

from .cylinder_lift import PARAMETER_NAMES, CylinderLiftEnv, CylinderLiftVectorEnv

__all__ = ["ENV_ID", "PARAMETER_NAMES", "CylinderLiftEnv", "CylinderLiftVectorEnv"]

ENV_ID = "warpdem/CylinderLift-v0"

if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point="envs.cylinder_lift:CylinderLiftEnv",
                 vector_entry_point="envs.cylinder_lift:CylinderLiftVectorEnv")
