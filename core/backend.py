"""The interface a model-checking backend implements.

A backend sees only :mod:`voxcegar.core.model` and :mod:`voxcegar.core.result`;
it never imports the grid, the scenario or the abstraction.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar, Optional

from .model import Model
from .result import BackendError, CheckResult, ProgressFn


class ModelNotSupported(BackendError):
    """The backend cannot represent this model (a capability limit the message names); never a verdict."""


class Backend(ABC):
    """Subclass, set the class attributes, register through ``register_backends``."""

    name: ClassVar[str]
    description: ClassVar[str] = ""
    #: what the backend can do: "proof" (can say SAFE), "shortest" (its
    #: counterexamples are shortest), "inputs" (handles model inputs), ...
    capabilities: ClassVar[frozenset[str]] = frozenset()
    #: environment encoding used when the user does not choose one
    preferred_encoding: ClassVar[str] = "boxes"
    #: option name -> (type, default, help); unknown options are refused at selection
    options: ClassVar[dict[str, tuple[type, Any, str]]] = {}

    def __init__(self, **opts: Any) -> None:
        unknown = sorted(set(opts) - set(self.options))
        if unknown:
            known = ", ".join(sorted(self.options)) or "none"
            raise ValueError(f"backend {self.name} has no option {unknown[0]!r} (its options: {known})")
        self.opts = {k: d for k, (_, d, _) in self.options.items()}
        for k, v in opts.items():
            typ = self.options[k][0]
            try:
                self.opts[k] = typ(v) if not isinstance(v, typ) else v
            except (TypeError, ValueError):
                raise ValueError(f"backend {self.name}: option {k} = {v!r} is not of type {typ.__name__}") from None

    @classmethod
    def availability(cls) -> tuple[bool, str]:
        """(available, detail): a version string when available, else why not."""
        return True, "built in"

    @abstractmethod
    def check(self, model: Model, *, timeout: Optional[float] = None,
              progress: Optional[ProgressFn] = None) -> CheckResult:
        """Check every invariant of ``model``. Never SAFE without a proof."""
