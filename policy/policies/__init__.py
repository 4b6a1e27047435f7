"""Policies by name: ``get_policy_kind("search")``, ``list_policies()``, ``register_policy(name, target)``.

A kind is registered as a ``"module:Class"`` string (a ``policy.policies.base.PolicyKind``) and
imported on first use. A new policy is its own module (a PolicyKind and its PolicySetup) plus one
``register_policy`` line; eval, validate, compare and the reports then run it by name.
"""

from __future__ import annotations

import importlib

from policy.policies.base import PolicyKind, PolicySetup, Prepared

_REGISTRY: dict[str, str] = {
    "search": "policy.policies.search:SearchKind",
    "lcbc": "policy.policies.lcbc:LCBCKind",
}

__all__ = ["PolicyKind", "PolicySetup", "Prepared", "get_policy_kind", "list_policies", "register_policy"]


def register_policy(name: str, target: str | type[PolicyKind], *, replace: bool = False) -> None:
    """Make ``name`` runnable: ``target`` is a PolicyKind subclass or its ``"module:Class"`` path."""
    if not name or not name.replace("_", "").isalnum():
        raise ValueError(f"policy name {name!r} must be letters, digits and underscores")
    if name in _REGISTRY and not replace:
        raise ValueError(f"policy {name!r} is already registered ({_REGISTRY[name]}); pass replace=True")
    if isinstance(target, type):
        target = f"{target.__module__}:{target.__qualname__}"
    _REGISTRY[name] = target


def unregister_policy(name: str) -> None:
    """Forget ``name`` (tests that register a toy policy)."""
    _REGISTRY.pop(name, None)


def list_policies() -> list[str]:
    """The names eval's ``--policy`` takes, in registration order."""
    return list(_REGISTRY)


def get_policy_kind(name: str) -> PolicyKind:
    """The kind registered under ``name``; an unknown name is a ValueError listing the choices."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown policy {name!r}; choose one of: {', '.join(_REGISTRY)}")
    module, _, attr = _REGISTRY[name].partition(":")
    cls = getattr(importlib.import_module(module), attr)
    if not (isinstance(cls, type) and issubclass(cls, PolicyKind)):
        raise TypeError(f"{_REGISTRY[name]} (registered as {name!r}) is not a policy.policies.base.PolicyKind")
    return cls()
