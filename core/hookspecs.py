"""pluggy markers and hook specifications; nothing else lives here."""

from pluggy import HookimplMarker, HookspecMarker

hookspec = HookspecMarker("voxcegar")
hookimpl = HookimplMarker("voxcegar")


@hookspec
def register_backends(register):
    """Offer model-checking backends: call ``register(BackendClass)`` for each."""


@hookspec
def register_refiners(register):
    """Offer refinement strategies: call ``register(RefinerClass)`` for each."""


@hookspec
def register_encodings(register):
    """Offer encodings of the model's ``solid`` predicate: call ``register(EncodingClass)`` for each."""


@hookspec
def register_sources(register):
    """Offer environment sources (TOML keys, validation, loader, info): call ``register(SourceClass)`` for each."""


@hookspec
def register_commands(register):
    """Offer command-line sub-commands: call ``register(voxcegar.core.command.Command(...))`` for each."""
