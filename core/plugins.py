"""The one plugin manager: built-ins and entry-point plugins, loaded lazily.

Built-in backends, refiners and encodings register through the same hooks as a
third party. Third parties declare ``[project.entry-points.voxcegar]``. The
environment variable ``VOXCEGAR_PLUGINS`` is an allow-list of entry-point names
(comma separated; empty string = load none) for reproducible runs.
"""

from __future__ import annotations

import importlib
import os
from typing import Any

import pluggy

from . import hookspecs

DEFAULT_PLUGINS = (
    "voxcegar.backends.explicit",
    "voxcegar.backends.smv",
    "voxcegar.backends.bmc",
    "voxcegar.plugins.refiners",
    "voxcegar.core.encode",
)

pm = pluggy.PluginManager("voxcegar")
pm.add_hookspecs(hookspecs)
_loaded = False


class PluginError(ValueError):
    """A plugin is missing, clashes with another, or cannot be used."""


def load_plugins() -> None:
    """Register built-ins and entry points once; later calls do nothing."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    for name in DEFAULT_PLUGINS:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # not written yet in this checkout
                continue
            raise
        if not pm.is_registered(mod):
            pm.register(mod, name)
    allow = os.environ.get("VOXCEGAR_PLUGINS")
    if allow is None:
        pm.load_setuptools_entrypoints("voxcegar")
    elif allow.strip():
        for ep_name in (a.strip() for a in allow.split(",") if a.strip()):
            if not pm.load_setuptools_entrypoints("voxcegar", name=ep_name):
                import sys
                print(f"voxcegar: warning: VOXCEGAR_PLUGINS names {ep_name!r}, but no installed package "
                      f"has that entry point in the group voxcegar", file=sys.stderr)


def _collect(hook: str) -> dict[str, Any]:
    load_plugins()
    found: dict[str, Any] = {}

    def register(cls: Any) -> None:
        name = getattr(cls, "name", None)
        if not isinstance(name, str) or not name:
            raise PluginError(f"{cls!r} has no name")
        if name in found and found[name] is not cls:
            raise PluginError(f"two plugins register the {hook.split('_', 1)[1][:-1]} name {name!r}")
        found[name] = cls

    getattr(pm.hook, hook)(register=register)
    return found


def backends() -> dict[str, Any]:
    """name -> Backend class, for every registered backend (available or not)."""
    return _collect("register_backends")


def refiners() -> dict[str, Any]:
    return _collect("register_refiners")


def encodings() -> dict[str, Any]:
    return _collect("register_encodings")


def _pick(kind: str, table: dict[str, Any], name: str) -> Any:
    if name not in table:
        known = ", ".join(sorted(table)) or "none"
        raise PluginError(f"unknown {kind} {name!r} (registered: {known})")
    return table[name]


def get_backend(name: str) -> Any:
    """The Backend class ``name``; PluginError if unknown or not available here."""
    cls = _pick("backend", backends(), name)
    ok, detail = cls.availability()
    if not ok:
        raise PluginError(f"backend {name!r} is not available: {detail}")
    return cls


def get_refiner(name: str) -> Any:
    return _pick("refinement strategy", refiners(), name)


def get_encoding(name: str) -> Any:
    return _pick("encoding", encodings(), name)
