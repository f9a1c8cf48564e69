"""Baseline controllers with the shared policy interface (see :mod:`baselines.base`).

``baselines.make(name, env, **design)`` creates a policy by name; ``baselines.names()``
lists the valid names.
"""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym

from baselines.base import Policy
from baselines.heading_pd import HeadingPD
from baselines.indirect_adaptive import IndirectAdaptive
from baselines.mrac_output import MRACOutput
from baselines.mrac_state import MRACState
from baselines.sdre import SDRE, ConstrainedSDRE

__all__ = ["Policy", "design_parameters", "make", "names", "policy_class", "register"]

_REGISTRY: dict[str, type[Policy]] = {}


def register(cls: type[Policy]) -> type[Policy]:
    """Register a policy class under ``cls.name``."""
    if not cls.name or cls.name in _REGISTRY:
        raise ValueError(f"policy name {cls.name!r} is empty or already registered")
    _REGISTRY[cls.name] = cls
    return cls


def names() -> list[str]:
    """Valid names for :func:`make`."""
    return sorted(_REGISTRY)


def policy_class(name: str) -> type[Policy]:
    """The class registered as ``name`` (for its design keywords and ``env_kwargs``)."""
    cls = _REGISTRY.get(name)
    if cls is None:
        raise ValueError(f"unknown controller {name!r}; valid: {names()}")
    return cls


def design_parameters(name: str) -> list[str]:
    """Design keywords accepted by ``make(name, env, ...)``."""
    return [p for p in inspect.signature(policy_class(name).__init__).parameters if p not in ("self", "env")]


def make(name: str, env: gym.Env, **design: Any) -> Policy:
    """Create the policy ``name`` for ``env`` with design overrides ``design``."""
    cls = policy_class(name)
    valid = design_parameters(name)
    unknown = sorted(set(design) - set(valid))
    if unknown:
        raise TypeError(f"unknown design parameter(s) {unknown} for {name!r}; valid: {valid}")
    return cls(env, **design)


for _policy_class in (HeadingPD, SDRE, ConstrainedSDRE, MRACState, MRACOutput, IndirectAdaptive):
    register(_policy_class)
