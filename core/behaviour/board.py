"""The blackboard as the compiler ticks it: its values are the model's, not the compiler's.

The compiled model keeps each blackboard entry as a state variable (docs/behaviour.md, "The blackboard"), so the
compiler ticks a tree node state without knowing the entries' values. A :class:`Board` knows which entries are
set (that is part of the tree state: only writes set an entry) and the values this tick has *assumed* for the
entries it read: reading an entry with no assumption raises :class:`Fork`, and the compiler ticks again once per
value the entry can hold, with that value assumed. The assumptions of a tick are its guard; the values it wrote
are its update.
"""

from __future__ import annotations

from collections.abc import Mapping

from .script import Value


class Fork(Exception):  # noqa: N818 (not an error: the compiler's signal to split on an entry's value)
    """A tick read ``name``, set but with no assumed value: tick again per value."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.name = name


def value_key(v: Value) -> tuple[str, Value]:
    """A value with its type: ``True == 1`` in Python, not on the blackboard."""
    return type(v).__name__, v


class Board:
    """A blackboard whose set entries are ``present``; reads see this tick's writes, then ``assumed``.

    Supports what the tick and the scripts use of a dict: ``in``, ``[]``, ``get``, assignment, ``copy``."""

    __slots__ = ("present", "assumed", "written")

    def __init__(self, present: frozenset[str], assumed: Mapping[str, Value],
                 written: dict[str, Value] | None = None) -> None:
        self.present = present
        self.assumed = assumed
        self.written: dict[str, Value] = {} if written is None else written

    def __contains__(self, name: object) -> bool:
        return name in self.written or name in self.present

    def __getitem__(self, name: str) -> Value:
        if name in self.written:
            return self.written[name]
        if name in self.assumed:
            return self.assumed[name]
        if name in self.present:
            raise Fork(name)
        raise KeyError(name)

    def get(self, name: str, default: Value | None = None) -> Value | None:
        return self[name] if name in self else default

    def __setitem__(self, name: str, value: Value) -> None:
        self.written[name] = value

    def copy(self) -> Board:
        return Board(self.present, self.assumed, dict(self.written))

    def update(self) -> dict[str, Value]:
        """The entries this tick changed: its writes, less those that stored the value it assumed."""
        return {k: v for k, v in self.written.items()
                if k not in self.assumed or value_key(self.assumed[k]) != value_key(v)}
