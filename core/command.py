"""A command a plugin adds to the command line (``register_commands``), e.g. ``voxcegar install nusmv``."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from collections.abc import Callable


@dataclass(frozen=True)
class Command:
    """name: the sub-command; add_arguments(parser) declares its flags; run(args) -> exit code."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
