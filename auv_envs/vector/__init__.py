"""Native vector environments (all rows stepped by one set of NumPy operations) and an SB3 adapter.

* :class:`BAUVYawVectorEnv`: ``gym.make_vec("BAUVYaw-v0", num_envs=N)``.
* :class:`DivePlaneVectorEnv`: ``gym.make_vec("DivePlane-v0", num_envs=N)``.
* :func:`auv_envs.vector.sb3.make_sb3_vec_env`: a stable-baselines3 ``VecEnv`` over them
  (import ``auv_envs.vector.sb3`` explicitly: it needs stable-baselines3).

See docs/vector.md.
"""

from auv_envs.vector.bauv_yaw import BAUVYawVectorEnv
from auv_envs.vector.common import parse_autoreset_mode
from auv_envs.vector.dive_plane import DivePlaneVectorEnv

__all__ = ["BAUVYawVectorEnv", "DivePlaneVectorEnv", "parse_autoreset_mode"]
