"""Every error voxcegar raises on purpose, under one root; the CLI maps the classes to exit codes.

A second base (ValueError, RuntimeError) keeps each error catchable the way Python code expects.
"""

from __future__ import annotations


class VoxcegarError(Exception):
    """Root of voxcegar's errors; anything else reaching the CLI is a bug (exit 6)."""


class InputError(VoxcegarError, ValueError):
    """Bad input: arguments, a scenario file, a grid or mesh file, limits it exceeds (exit 3)."""


class PluginError(VoxcegarError, ValueError):
    """A backend, strategy, encoding, source or command is unknown, unavailable or failed inside (exit 4)."""


class InstallError(VoxcegarError, RuntimeError):
    """Installing a checker binary failed (exit 5)."""


class BackendError(VoxcegarError, RuntimeError):
    """The checker failed (crash, bad exit, unparsable output); never a verdict."""


class ModelError(VoxcegarError, ValueError):
    """A model is not well formed, or a reachable next value leaves its variable's range."""


#: exit codes by class, most specific first (the CLI's table, documented in README)
EXIT_CODES: tuple[tuple[type[VoxcegarError], int], ...] = ((InputError, 3), (PluginError, 4), (InstallError, 5))
