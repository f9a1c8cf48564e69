"""auv-envs: Gymnasium environments for AUV control, with the thesis controllers as baselines.

Importing the package registers the environments; ``gym.make("auv_envs:BAUVYaw-v0")`` works
without a prior import.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

if "BAUVYaw-v0" not in registry:
    register(
        id="BAUVYaw-v0",
        entry_point="auv_envs.envs.bauv_yaw:BAUVYawEnv",
        vector_entry_point="auv_envs.vector.bauv_yaw:BAUVYawVectorEnv",
    )
if "DivePlane-v0" not in registry:
    register(
        id="DivePlane-v0",
        entry_point="auv_envs.envs.dive_plane:DivePlaneEnv",
        vector_entry_point="auv_envs.vector.dive_plane:DivePlaneVectorEnv",
    )

__all__ = ["__version__"]
