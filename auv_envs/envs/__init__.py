"""Gymnasium environments of auv-envs (one environment per module)."""

from auv_envs.envs.bauv_yaw import BAUVYawEnv
from auv_envs.envs.dive_plane import DivePlaneEnv

__all__ = ["BAUVYawEnv", "DivePlaneEnv"]
