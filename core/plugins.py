"""The one plugin manager: built-ins and entry-point plugins, loaded lazily.

Built-in backends, refiners and encodings register through the same hooks as a
third party. Third parties declare ``[project.entry-points.voxcegar]``. The
environment variable ``VOXCEGAR_PLUGINS`` is an allow-list of entry-point names
(comma separated; empty string = load none) for reproducible runs.

Whatever goes wrong inside a plugin (its import, its registration, a hook that
raises, a class without a name, two plugins claiming one name) is a
:class:`PluginError` that names the plugin and the distribution it came from;
the command line turns it into exit code 4. :func:`origin` names where a
registered class came from, for errors raised later inside its methods
(:func:`failure` wraps such an error).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import re
from typing import Any

import pluggy

from . import errors, hookspecs

DEFAULT_PLUGINS = (
    "voxcegar.backends.explicit",
    "voxcegar.backends.smv",
    "voxcegar.backends.bmc",
    "voxcegar.backends.nusmv_install",
    "voxcegar.plugins.refiners",
    "voxcegar.core.encode",
    "voxcegar.core.sources.builtin",
)
GROUP = "voxcegar"
KINDS = {"register_backends": "backend", "register_refiners": "strategy", "register_encodings": "encoding",
         "register_sources": "source", "register_commands": "command"}

pm = pluggy.PluginManager("voxcegar")
pm.add_hookspecs(hookspecs)
_loaded = False
_load_error: PluginError | None = None
_entry_points: list[str] = []             # plugin names this module loaded from entry points
_origins: dict[Any, tuple[str, str, str]] = {}  # class -> (kind, name, plugin name), filled by _collect


PluginError = errors.PluginError  # a plugin is missing, clashes with another, cannot be used or failed


def load_plugins() -> None:
    """Register built-ins and entry points once; later calls do nothing (or raise the same error again)."""
    global _loaded, _load_error
    if _loaded:
        if _load_error is not None:
            raise _load_error
        return
    _loaded = True
    for name in DEFAULT_PLUGINS:
        try:
            mod = importlib.import_module(name)
        except ImportError as exc:  # a built-in must import: a packaging bug, not a choice
            raise PluginError(f"built-in plugin {name} cannot be imported: {type(exc).__name__}: {exc}") from exc
        if not pm.is_registered(mod):
            pm.register(mod, name)
    allow = os.environ.get("VOXCEGAR_PLUGINS")
    wanted = None if allow is None else [a.strip() for a in allow.split(",") if a.strip()]
    try:
        _load_entry_points(wanted)
    except PluginError as exc:
        _load_error = exc
        raise


def reset() -> None:
    """Forget the entry-point plugins loaded so far; the next lookup reads ``VOXCEGAR_PLUGINS`` and loads again.

    For tests and long-lived hosts that change the environment. Built-ins and plugins registered by hand stay.
    """
    global _loaded, _load_error
    for name in _entry_points:
        if pm.get_plugin(name) is not None:
            pm.unregister(name=name)
    _entry_points.clear()
    _loaded, _load_error = False, None


def _dist_label(dist: Any) -> str:
    name = dist.metadata["Name"]  # None when the package was uninstalled under a running process
    return f"{name} {dist.version}" if name else "a package that is no longer installed"


def _entry_point_table() -> dict[str, list[tuple[Any, Any]]]:
    """Entry-point name -> [(entry point, distribution)] in the group, one row per distinct distribution."""
    seen: set[str] = set()
    table: dict[str, list[tuple[Any, Any]]] = {}
    for dist in importlib.metadata.distributions():
        key = re.sub(r"[-_.]+", "-", (dist.metadata["Name"] or "").lower())
        if key in seen:  # the same distribution found twice on sys.path: the first one is the one imported
            continue
        seen.add(key)
        for ep in dist.entry_points:
            if ep.group == GROUP:
                table.setdefault(ep.name, []).append((ep, dist))
    return table


def _load_entry_points(wanted: list[str] | None) -> None:
    import sys

    table = _entry_point_table()
    for ep_name in wanted or []:
        if ep_name not in table:
            print(f"voxcegar: warning: VOXCEGAR_PLUGINS names {ep_name!r}, but no installed package "
                  f"has that entry point in the group {GROUP}", file=sys.stderr)
    for ep_name, found in table.items():
        if wanted is not None and ep_name not in wanted:
            continue
        if len(found) > 1:
            who = " and ".join(f"{_dist_label(d)} ({ep.value})" for ep, d in found)
            raise PluginError(f"two installed packages declare the plugin {ep_name!r} in the entry-point group "
                              f"{GROUP}: {who}; uninstall one, or choose with VOXCEGAR_PLUGINS")
        ep, dist = found[0]
        if pm.has_plugin(ep_name) or pm.is_blocked(ep_name):
            continue
        where = f"plugin {ep_name!r} ({_dist_label(dist)}, entry point {ep.value})"
        hint = " (VOXCEGAR_PLUGINS=name,... loads only the plugins it names)"
        try:
            plugin = ep.load()
        except Exception as exc:
            raise PluginError(f"{where} cannot be imported: {type(exc).__name__}: {exc}{hint}") from exc
        try:  # loads the (now imported) module again, registers it and records its distribution
            pm.load_setuptools_entrypoints(GROUP, name=ep_name)
        except Exception as exc:  # a hookimpl with unknown arguments, a name pluggy already knows, ...
            raise PluginError(f"{where} cannot be registered: {type(exc).__name__}: {exc}{hint}") from exc
        if pm.get_plugin(ep_name) is plugin:
            _entry_points.append(ep_name)


def describe_plugin(plugin_name: str) -> str:
    """How an error names a registered plugin: built-in, its distribution, or registered directly."""
    if plugin_name in DEFAULT_PLUGINS:
        return f"built-in plugin {plugin_name}"
    plugin = pm.get_plugin(plugin_name)
    for p, dist in pm.list_plugin_distinfo():
        if p is plugin:
            return f"plugin {plugin_name!r} from {dist.project_name} {dist.version}"
    return f"plugin {plugin_name!r} (registered directly, not from an installed package)"


def _source(plugin_name: str) -> str:
    """The short form used by :func:`origin`: ``built-in`` or ``from DIST VERSION``."""
    if plugin_name in DEFAULT_PLUGINS:
        return "(built-in)"
    plugin = pm.get_plugin(plugin_name)
    for p, dist in pm.list_plugin_distinfo():
        if p is plugin:
            return f"from {dist.project_name} {dist.version}"
    return f"from plugin {plugin_name!r} (registered directly, not from an installed package)"


def _collect(hook: str) -> dict[str, Any]:
    """name -> class for one register hook, calling each plugin's implementation on its own, so that an error
    names the plugin it came from."""
    load_plugins()
    kind = KINDS[hook]
    found: dict[str, Any] = {}
    owner: dict[str, str] = {}
    impls = getattr(pm.hook, hook).get_hookimpls()
    everyone = [i.plugin for i in impls]
    for impl in reversed(impls):  # pluggy's own order: the last registered first
        who = impl.plugin_name

        def register(cls: Any, _who: str = who) -> None:
            name = getattr(cls, "name", None)
            if not isinstance(name, str) or not name:
                raise PluginError(f"{describe_plugin(_who)} registers a {kind} without a name: {cls!r}")
            if name in found and found[name] is not cls:
                raise PluginError(f"two plugins register the {kind} name {name!r}: {describe_plugin(owner[name])} "
                                  f"({_qualname(found[name])}) and {describe_plugin(_who)} ({_qualname(cls)})")
            if name not in found:
                found[name], owner[name] = cls, _who
                _origins[cls] = (kind, name, _who)

        caller = pm.subset_hook_caller(hook, [p for p in everyone if p is not impl.plugin])
        try:
            caller(register=register)
        except PluginError:
            raise
        except Exception as exc:
            raise PluginError(f"{describe_plugin(who)} failed in {hook}: {type(exc).__name__}: {exc}") from exc
    return found


def _qualname(cls: Any) -> str:
    return f"{getattr(cls, '__module__', '?')}.{getattr(cls, '__qualname__', repr(cls))}"


def origin(obj: Any) -> str:
    """Where a registered backend, strategy or encoding (a class or an instance of one) came from.

    ``"strategy 'whole-trace' from voxcegar-whole-trace 0.1.0"``, ``"backend 'explicit' (built-in)"``; a class no
    plugin registered is named by its module and class.
    """
    cls = obj if isinstance(obj, type) else type(obj)
    if cls not in _origins:
        for hook in KINDS:
            try:
                _collect(hook)
            except PluginError:
                pass
    if cls not in _origins:
        return f"{_qualname(cls)} (not registered by any plugin)"
    kind, name, who = _origins[cls]
    return f"{kind} {name!r} {_source(who)}"


def is_builtin(obj: Any) -> bool:
    """True when a built-in plugin registered this class (or the class of this instance)."""
    cls = obj if isinstance(obj, type) else type(obj)
    if cls not in _origins:
        origin(cls)
    return cls in _origins and _origins[cls][2] in DEFAULT_PLUGINS


def failure(obj: Any, during: str, exc: BaseException) -> PluginError:
    """A PluginError for an exception raised inside a plugin's method, naming where the plugin came from.

    ``raise plugins.failure(strategy, "plan", exc) from exc`` gives
    ``strategy 'whole-trace' from voxcegar-whole-trace 0.1.0 failed in plan(): ZeroDivisionError: ...``.
    """
    return PluginError(f"{origin(obj)} failed in {during}(): {type(exc).__name__}: {exc}")


def commands() -> dict[str, Any]:
    """name -> Command (core/command.py) that plugins add to the command line."""
    return _collect("register_commands")


def backends() -> dict[str, Any]:
    """name -> Backend class, for every registered backend (available or not)."""
    return _collect("register_backends")


def refiners() -> dict[str, Any]:
    return _collect("register_refiners")


def encodings() -> dict[str, Any]:
    return _collect("register_encodings")


def sources() -> dict[str, Any]:
    """name -> environment Source class (core/sources), built-in and from plugins."""
    return _collect("register_sources")


def _pick(kind: str, table: dict[str, Any], name: str) -> Any:
    if name not in table:
        known = ", ".join(sorted(table)) or "none"
        raise PluginError(f"unknown {kind} {name!r} (registered: {known})")
    return table[name]


def get_backend(name: str, requires: frozenset[str] | set[str] = frozenset()) -> Any:
    """The Backend class ``name``; PluginError if unknown, not available here, or lacking a capability in
    ``requires`` (core/backend.py CAPABILITIES), as pySMT's factory filters solvers by logic."""
    from .backend import missing_capabilities
    cls = _pick("backend", backends(), name)
    lacks = missing_capabilities(cls, requires)
    if lacks:
        raise PluginError(f"backend {name!r} lacks {', '.join(lacks)} (it has: "
                          f"{', '.join(sorted(cls.capabilities)) or 'none'})")
    try:
        ok, detail = cls.availability()
    except Exception as exc:
        raise failure(cls, "availability", exc) from exc
    if not ok:
        raise PluginError(f"backend {name!r} is not available: {detail}")
    return cls


def get_refiner(name: str) -> Any:
    return _pick("refinement strategy", refiners(), name)


def get_encoding(name: str) -> Any:
    return _pick("encoding", encodings(), name)


def get_source(name: str) -> Any:
    return _pick("environment source", sources(), name)
