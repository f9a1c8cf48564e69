"""Policy sources: where the evaluation gets policies that are not baselines (e.g. trained agents).

A source turns a target string (for ``--agent PATH``: a file path) into a policy with the
baselines' interface: ``predict(observation, state, episode_start, deterministic)``, optionally
``reset()``, ``env_id`` (the environment it was made for), ``env_kwargs`` (the env keywords it
needs to observe what it expects) and ``for_env(env)`` (the policy set up for one env the
evaluation built, called for every env: a trained agent's control-limit compensation, a residual
agent's base controller designed on that env's nominal model). The evaluation names no package
that provides sources; packages above it register theirs:

* as an entry point of the group :data:`ENTRY_POINT_GROUP` in their ``pyproject.toml``
  (the project's ``agents`` package registers ``agent = "agents.source:SOURCE"``), found
  through the installed metadata in every process, pool workers included; or
* at run time with :func:`register_source` (seen by this process and forked workers).

A source registered at run time takes precedence over an entry point of the same name.
"""

from __future__ import annotations

import importlib.metadata
from typing import Any, Protocol, runtime_checkable

__all__ = ["ENTRY_POINT_GROUP", "PolicySource", "get_source", "register_source", "source_names", "unregister_source"]

#: Entry point group that packages use to provide policy sources.
ENTRY_POINT_GROUP = "auv_envs.policy_sources"


@runtime_checkable
class PolicySource(Protocol):
    """What the evaluation needs of a source of policies."""

    def check(self, target: str) -> None:
        """Raise ``ValueError`` with a message for the user if ``target`` cannot be loaded here (cheap)."""

    def load(self, target: str) -> Any:
        """The policy for ``target`` (called once per worker process and target)."""


_REGISTERED: dict[str, PolicySource] = {}
_LOADED: dict[str, PolicySource] = {}


def register_source(name: str, source: PolicySource) -> None:
    """Register ``source`` under ``name`` for this process (replacing an earlier one of that name)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"a policy source name must be an identifier, got {name!r}")
    if not isinstance(source, PolicySource):
        raise TypeError(f"a policy source needs check(target) and load(target) methods, got {source!r}")
    _REGISTERED[name] = source


def unregister_source(name: str) -> None:
    """Remove a source registered with :func:`register_source` (entry points stay)."""
    _REGISTERED.pop(name, None)


def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def source_names() -> list[str]:
    """Names of the sources available in this process."""
    return sorted(set(_REGISTERED) | set(_entry_points()))


def get_source(name: str) -> PolicySource:
    """The source ``name``; ``LookupError`` saying how to provide one if there is none."""
    if name in _REGISTERED:
        return _REGISTERED[name]
    if name not in _LOADED:
        ep = _entry_points().get(name)
        if ep is None:
            raise LookupError(
                f"no policy source {name!r} is installed (entry point group {ENTRY_POINT_GROUP!r}; "
                f"available: {', '.join(source_names()) or 'none'})"
            )
        try:
            source = ep.load()
        except Exception as err:  # a broken provider: say which entry point, not a bare ImportError
            raise LookupError(
                f"policy source {name!r} ({ep.value}) cannot be loaded: {type(err).__name__}: {err}"
            ) from err
        if not isinstance(source, PolicySource):
            raise LookupError(f"entry point {ep.value!r} of {ENTRY_POINT_GROUP!r} is not a policy source")
        _LOADED[name] = source
    return _LOADED[name]
