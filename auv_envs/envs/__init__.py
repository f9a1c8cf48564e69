"""Gymnasium environments of auv-envs (one environment per module)."""

from auv_envs.envs.bauv_yaw import BAUVYawEnv

__all__ = ["BAUVYawEnv"]
