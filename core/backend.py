"""The interface a model-checking backend implements.

A backend sees only :mod:`voxcegar.core.model` and :mod:`voxcegar.core.result`;
it never imports the grid, the scenario or the abstraction.
"""

from __future__ import annotations

import math
import re
from abc import ABC, abstractmethod
from typing import Any, ClassVar

from .model import Model
from .result import BackendError, CheckResult, ProgressFn


#: the capabilities a backend declares; selection (plugins.get_backend, the loop) filters on them
PROOF = "proof"          # can prove SAFE (a complete search, a fixpoint, induction)
SHORTEST = "shortest"    # its counterexamples are shortest (the workflow then equals the direct run)
INPUTS = "inputs"        # checks models with free inputs (the collision model's probe)
CHOICE = "choice"        # checks nondeterministic next (several options: branches in the behaviour)
CAPABILITIES = (PROOF, SHORTEST, INPUTS, CHOICE)
#: what the refinement loop's collision model needs of every backend
LOOP_NEEDS = frozenset({INPUTS, CHOICE})


def missing_capabilities(backend: Any, needs: frozenset[str] | set[str]) -> list[str]:
    """The capabilities in ``needs`` that ``backend`` (a class, or an instance with its options) lacks."""
    return sorted(set(needs) - set(backend.capabilities))


class ModelNotSupported(BackendError):
    """The backend cannot represent this model (a capability limit the message names); never a verdict."""


class Backend(ABC):
    """Subclass, set the class attributes, register through ``register_backends``."""

    name: ClassVar[str]
    description: ClassVar[str] = ""
    #: what the backend can do, from CAPABILITIES (an instance may narrow it by its options)
    capabilities: ClassVar[frozenset[str]] = frozenset()
    #: environment encoding used when the user does not choose one
    preferred_encoding: ClassVar[str] = "touched"
    #: option name -> (type, default, help); the type is bool, int, float, str or a tuple of the
    #: allowed strings (a choice). Unknown options and values that do not convert are refused.
    options: ClassVar[dict[str, tuple[Any, Any, str]]] = {}

    def __init__(self, **opts: Any) -> None:
        self.opts = {k: d for k, (_, d, _) in self.options.items()}
        self.opts.update(self.parse_options(opts))

    @classmethod
    def parse_options(cls, raw: dict[str, Any]) -> dict[str, Any]:
        """Options converted by their declared types: command-line strings, or values of the type.

        Raises PluginError naming the option, the value and what was expected: bools take
        true/false/yes/no/on/off/1/0 (any case), ints only integer text, floats finite numbers,
        choices one of their strings.
        """
        from .plugins import PluginError
        out: dict[str, Any] = {}
        for k, v in raw.items():
            if k not in cls.options:
                known = ", ".join(sorted(cls.options)) or "none"
                raise PluginError(f"backend {cls.name} has no option {k!r} (its options: {known})")
            typ = cls.options[k][0]
            try:
                out[k] = convert_option(typ, v)
            except ValueError as exc:
                raise PluginError(f"backend {cls.name}: option {k} = {v!r}: {exc}") from None
        return out
    @classmethod
    def availability(cls) -> tuple[bool, str]:
        """(available, detail): a version string when available, else why not."""
        return True, "built in"

    @abstractmethod
    def check(self, model: Model, *, timeout: float | None = None,
              progress: ProgressFn | None = None) -> CheckResult:
        """Check every invariant of ``model``. Never SAFE without a proof."""


_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")
_INT_TEXT = re.compile(r"^[+-]?[0-9]+$")


def option_type_name(typ: Any) -> str:
    if isinstance(typ, tuple):
        return "one of " + ", ".join(typ)
    return {bool: "a boolean (true/false, yes/no, on/off, 1/0)", int: "an integer",
            float: "a finite number", str: "a string"}.get(typ, getattr(typ, "__name__", str(typ)))


def convert_option(typ: Any, v: Any) -> Any:
    """``v`` (a string from the command line, or a value) as ``typ``; ValueError says what was expected."""
    want = f"expected {option_type_name(typ)}"
    if isinstance(typ, tuple):  # a choice
        if isinstance(v, str) and v.strip() in typ:
            return v.strip()
        raise ValueError(want)
    if typ is bool:
        if isinstance(v, bool):
            return v
        if isinstance(v, str) and v.strip().lower() in _TRUE + _FALSE:
            return v.strip().lower() in _TRUE
        raise ValueError(want)
    if typ is int:
        if isinstance(v, int) and not isinstance(v, bool):
            return v
        if isinstance(v, str) and _INT_TEXT.match(v.strip()):
            return int(v.strip())
        raise ValueError(want)
    if typ is float:
        if isinstance(v, bool):
            raise ValueError(want)
        if isinstance(v, (int, float)):
            x = float(v)
        elif isinstance(v, str):
            try:
                x = float(v.strip())
            except ValueError:
                raise ValueError(want) from None
        else:
            raise ValueError(want)
        if not math.isfinite(x):
            raise ValueError(want)
        return x
    if typ is str:
        if isinstance(v, str):
            return v
        raise ValueError(want)
    raise ValueError(f"undeclared option type {typ!r}")
