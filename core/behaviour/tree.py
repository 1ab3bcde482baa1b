"""The parsed behaviour tree: the one structure the compiler and the reference interpreter both read.

The front end (:mod:`.xml`) resolves ``<include>`` and expands every ``SubTree`` in place, so a ``BtNode``
tree is self-contained: blackboard names are global (a SubTree's private entries are renamed apart, its
remapped ports replaced by the parent's names), and every node keeps the file and line it came from.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import InputError


@dataclass
class BtNode:
    """One node of an expanded tree.

    kind     : the node type as written (``Sequence``, ``RetryUntilSuccessful``, ``MoveL``, ``IsHumanNear``);
               the long form ``<Action ID="MoveL"/>`` is normalised to ``MoveL``
    name     : the ``name`` attribute, else ``kind``
    attrs    : every other attribute as written (ports, ``_skipIf`` ...); blackboard references ``{x}`` already
               renamed to the global entry
    children : in document order
    path     : ``MainTree/Fallback/IsHumanNear`` style, unique in the tree (a ``[i]`` suffix where siblings share a
               name); the name users see in counterexamples
    file, line : where the element is written (the included or the main file)
    """

    kind: str
    name: str
    attrs: dict[str, str] = field(default_factory=dict)
    children: list[BtNode] = field(default_factory=list)
    path: str = ""
    file: str = ""
    line: int = 0

    def walk(self):
        """This node and its descendants, pre-order."""
        yield self
        for c in self.children:
            yield from c.walk()


class BehaviourError(InputError):
    """A tree outside the supported subset or malformed: one line naming the file, the line and the node (exit 3)."""

    def __init__(self, file: str, line: int, message: str) -> None:
        self.file, self.line, self.message = file, line, message
        super().__init__(f"{file}:{line}: {message}")
