"""BehaviorTree.CPP v4 XML (as Groot2 writes it) -> one expanded :class:`BtNode` tree.

What BehaviorTree.CPP's ``src/xml_parsing.cpp`` does, and voxcegar follows:

- ``<root BTCPP_format="4">``; every ``<include path=...>`` is loaded relative to the including file, before the
  trees of the including file; ``<TreeNodesModel>`` (at most one per file) declares SubTree ports (mandatory, or
  with a ``default``) and leaf models (their ``ID`` is mandatory);
- the main tree is ``main``, else the first file's ``main_tree_to_execute``, else the only tree;
- ``<Action ID="MoveL"/>`` is ``<MoveL/>``; a ``<BehaviorTree>`` has exactly one child, a decorator one, a
  control at least one, a leaf and a ``<SubTree>`` none;
- a SubTree gets its own blackboard: a port ``goal="{g}"`` (or ``goal="{=}"``) makes ``goal`` the parent's
  ``g``; ``_autoremap="true"`` makes every name not starting with ``_`` the parent's same name; a literal port
  ``goal="pick_above"`` sets the subtree's own entry (an int if it reads as one, else a string; ``true`` /
  ``false`` are bools here, the typed subset's reading of them); ``@x`` is the root blackboard's ``x``.
  ``XMLParser::PImpl::recursivelyCreateSubtree`` writes a literal port into the new blackboard once, when the
  tree is created (``new_bb->set``, with autoremapping switched off around it), never when the SubTree starts;
  the entry is then in the subtree's own storage, which ``Blackboard::getEntry`` searches before any remapping,
  so under ``_autoremap`` too the name stays the subtree's own.

voxcegar differs where it must: a missing or other ``BTCPP_format`` is an error (BehaviorTree.CPP only warns,
and a v3 file would be misread), and so is every construct outside the supported subset.

Expansion: every SubTree is replaced in place by a ``SubTree`` pass-through node whose one child is the
subtree's root, and every blackboard name becomes global: the subtree's private entries are prefixed with its
name (``Pick.goal``, nested ``Task.Pick.goal``; made unique when two SubTrees share a name), remapped ones
become the parent's global name. Literal ports become the SubTree node's ``attrs["_init"]``, a script such as
``Pick.goal := 'pick_above'``: it is run once, into the initial blackboard, before the first tick (as the tree is
created), not when the SubTree starts.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

from .script import INT_MAX, INT_MIN, parse_script
from .tree import BehaviourError, BtNode

#: BehaviorTree.CPP built-ins voxcegar models (docs/behaviour.md); children they take
CONTROLS = ("Sequence", "SequenceWithMemory", "ReactiveSequence", "Fallback", "ReactiveFallback",
            "IfThenElse", "WhileDoElse", "Parallel", "ParallelAll",
            "Switch2", "Switch3", "Switch4", "Switch5", "Switch6")
DECORATORS = ("Inverter", "ForceSuccess", "ForceFailure", "Repeat", "RetryUntilSuccessful",
              "KeepRunningUntilFailure", "RunOnce", "Delay", "Timeout", "Precondition")
LEAVES = ("AlwaysSuccess", "AlwaysFailure", "SetBlackboard", "Script", "ScriptCondition", "Sleep")
BUILTINS = frozenset(CONTROLS + DECORATORS + LEAVES)
#: BehaviorTree.CPP built-ins outside the subset: an error, never a user node type by accident
UNSUPPORTED_BUILTINS = frozenset((
    "AsyncSequence", "AsyncFallback", "SequenceStar", "TryCatch", "ManualSelector", "UnsetBlackboard",
    "LoopInt", "LoopBool", "LoopDouble", "LoopString", "WasEntryUpdated", "SkipUnlessUpdated",
    "WaitValueUpdate", "PopFromQueue", "QueueSize", "ConsumeQueue"))
#: attributes that hold scripts (on every node), and the per-type ones
CONDITION_ATTRS = ("_skipIf", "_successIf", "_failureIf", "_while",
                   "_onSuccess", "_onFailure", "_onHalted", "_post")
SCRIPT_PORTS = {"Script": ("code",), "ScriptCondition": ("code",), "Precondition": ("if",)}

#: ports a built-in cannot do without (BehaviorTree.CPP fails at the first tick; voxcegar when loading)
REQUIRED_PORTS = {"Script": ("code",), "ScriptCondition": ("code",), "SetBlackboard": ("output_key", "value"),
                  "Precondition": ("if",), "Repeat": ("num_cycles",), "RetryUntilSuccessful": ("num_attempts",),
                  "Delay": ("delay_msec",), "Timeout": ("msec",), "Sleep": ("msec",),
                  **{f"Switch{k}": ("variable",) + tuple(f"case_{i}" for i in range(1, k + 1)) for k in range(2, 7)}}

#: BehaviorTree.CPP's nesting limit (xml_parsing.cpp kMaxNestingDepth); and a bound on the expanded tree, whose
#: SubTrees may multiply (a tree using a subtree twice that uses another twice ...)
MAX_DEPTH = 256
MAX_NODES = 100_000

_CATEGORIES = ("Action", "Condition", "Control", "Decorator")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass
class _Element:
    """One XML element: tag, attributes in document order, element children, where it is."""

    tag: str
    attrs: dict[str, str]
    children: list[_Element]
    file: str
    line: int


def _parse_file(path: Path, shown: str, include_line: tuple[str, int] | None) -> _Element:
    """Read one XML file with line numbers (expat keeps them; ElementTree does not)."""
    try:
        data = path.read_bytes()
    except OSError as e:
        where = include_line or (shown, 0)
        raise BehaviourError(where[0], where[1], f"cannot read {str(path)!r}: {e.strerror or e}") from None
    stack: list[_Element] = []
    root: list[_Element] = []
    p = expat.ParserCreate()
    p.ordered_attributes = True

    def start(tag: str, attrs: list[str]) -> None:
        el = _Element(tag, dict(zip(attrs[::2], attrs[1::2], strict=True)), [], shown, p.CurrentLineNumber)
        (stack[-1].children if stack else root).append(el)
        stack.append(el)

    def end(_tag: str) -> None:
        stack.pop()

    p.StartElementHandler = start
    p.EndElementHandler = end
    try:
        p.Parse(data, True)
    except expat.ExpatError as e:
        raise BehaviourError(shown, e.lineno, f"malformed XML: {expat.errors.messages[e.code]}") from None
    return root[0]


@dataclass
class _Library:
    """The trees of the main file and everything it includes."""

    trees: dict[str, _Element] = field(default_factory=dict)
    subtree_ports: dict[str, dict[str, str | None]] = field(default_factory=dict)  # ID -> port -> default
    models: dict[str, str] = field(default_factory=dict)  # leaf / custom node ID -> category
    main_attr: str | None = None

    def load(self, path: Path, shown: str, chain: tuple[Path, ...],
             include_line: tuple[str, int] | None = None) -> None:
        root = _parse_file(path, shown, include_line)
        if root.tag != "root":
            raise BehaviourError(shown, root.line, f"the document element is <{root.tag}>, not <root>")
        fmt = root.attrs.get("BTCPP_format")
        if fmt != "4":
            raise BehaviourError(shown, root.line, "<root> needs BTCPP_format=\"4\", got "
                                 + ("none" if fmt is None else repr(fmt)))
        if not chain:
            self.main_attr = root.attrs.get("main_tree_to_execute")
        models = [c for c in root.children if c.tag == "TreeNodesModel"]
        if len(models) > 1:
            raise BehaviourError(shown, models[1].line, "only one <TreeNodesModel> is allowed")
        for c in root.children:
            if c.tag == "include":
                self._include(c, path, chain)
        for m in models:
            self._models(m)
        unnamed = 0
        n_trees = sum(c.tag == "BehaviorTree" for c in root.children)
        for c in root.children:
            if c.tag == "BehaviorTree":
                tid = c.attrs.get("ID")
                if tid is None:
                    if n_trees > 1:
                        raise BehaviourError(shown, c.line, "<BehaviorTree> needs an ID (the file has several)")
                    tid = f"BehaviorTree_{len(self.trees) + unnamed}"
                    unnamed += 1
                if tid in self.trees:
                    prev = self.trees[tid]
                    raise BehaviourError(shown, c.line, f"tree ID {tid!r} is also defined at {prev.file}:{prev.line}")
                if len(c.children) != 1:
                    raise BehaviourError(shown, c.line, f"<BehaviorTree ID={tid!r}> must have exactly 1 child, "
                                         f"has {len(c.children)}")
                self.trees[tid] = c
            elif c.tag not in ("include", "TreeNodesModel"):
                raise BehaviourError(shown, c.line, f"unexpected <{c.tag}> in <root> "
                                     "(BehaviorTree, include and TreeNodesModel are allowed)")

    def _include(self, el: _Element, path: Path, chain: tuple[Path, ...]) -> None:
        if "ros_pkg" in el.attrs:
            raise BehaviourError(el.file, el.line, "<include ros_pkg=...> is not supported (give a relative path)")
        rel = el.attrs.get("path")
        if rel is None:
            raise BehaviourError(el.file, el.line, "<include> needs a path attribute")
        target = (path.parent / rel).resolve()
        if target in chain + (path.resolve(),):
            raise BehaviourError(el.file, el.line, f"<include path={rel!r}>: a cycle of includes "
                                 f"({' -> '.join(p.name for p in chain + (path, target))})")
        if not target.is_file():
            raise BehaviourError(el.file, el.line, f"<include path={rel!r}>: no such file {str(target)!r}")
        self.load(target, str(Path(el.file).parent / rel), chain + (path.resolve(),), (el.file, el.line))

    def _models(self, m: _Element) -> None:
        for c in m.children:
            tid = c.attrs.get("ID")
            if tid is None:
                raise BehaviourError(c.file, c.line, f"<{c.tag}> in <TreeNodesModel> needs an ID")
            if c.tag == "SubTree":
                ports: dict[str, str | None] = {}
                for p in c.children:
                    if p.tag not in ("input_port", "output_port", "inout_port"):
                        continue
                    if "name" not in p.attrs:
                        raise BehaviourError(p.file, p.line, f"<{p.tag}> of SubTree model {tid!r} needs a name")
                    ports[p.attrs["name"]] = p.attrs.get("default")
                self.subtree_ports[tid] = ports
            elif c.tag in _CATEGORIES:
                self.models[tid] = c.tag
            else:
                raise BehaviourError(c.file, c.line, f"unexpected <{c.tag}> in <TreeNodesModel>")


class _Scope:
    """Blackboard names of one tree instance -> global names (BehaviorTree.CPP's blackboard chain, flattened)."""

    def __init__(self, parent: _Scope | None = None, prefix: str = "", remap: dict[str, str] | None = None,
                 autoremap: bool = False) -> None:
        self.parent, self.prefix, self.remap, self.autoremap = parent, prefix, remap or {}, autoremap

    def resolve(self, name: str) -> str:
        if name.startswith("@"):
            return name[1:]  # the root blackboard's entry
        if self.parent is None:
            return name
        if name in self.remap:
            return self.remap[name]
        if self.autoremap and not name.startswith("_"):
            return self.parent.resolve(name)
        return f"{self.prefix}.{name}"


def _is_pointer(v: str) -> bool:
    return len(v) >= 3 and v.startswith("{") and v.endswith("}")


class _Expander:
    def __init__(self, lib: _Library) -> None:
        self.lib = lib
        self.prefixes: set[str] = set()
        self.count = 0

    def fail(self, el: _Element, message: str) -> BehaviourError:
        return BehaviourError(el.file, el.line, message)

    def script(self, el: _Element, attr: str, scope: _Scope) -> str:
        """The attribute's script with global names; parse errors name the element's line."""
        try:
            s = parse_script(el.attrs[attr], el.file, el.line)
        except BehaviourError as e:
            raise self.fail(el, f"<{el.tag}> {attr}: {e.message}") from None
        for _, _, n in s._names:
            if "." in n:
                raise self.fail(el, f"{attr}={el.attrs[attr]!r}: the name {n!r} is outside the subset (no dots)")
        return s.renamed({n: scope.resolve(n) for _, _, n in s._names}).code

    def pointer(self, el: _Element, attr: str, value: str, scope: _Scope) -> str:
        name = value[1:-1]
        if name == "=":
            name = attr
        if not _NAME.match(name.removeprefix("@")):
            raise self.fail(el, f"{attr}={value!r}: {name!r} is not a blackboard name")
        return "{" + scope.resolve(name) + "}"

    def kind(self, el: _Element) -> str:
        if el.tag in _CATEGORIES or el.tag == "SubTree":
            if "ID" not in el.attrs:
                raise self.fail(el, f"<{el.tag}> needs an ID")
            return "SubTree" if el.tag == "SubTree" else el.attrs["ID"]
        if "ID" in el.attrs:
            raise self.fail(el, f"<{el.tag}> takes no ID attribute (only <Action>, <Condition>, <Control>, "
                            "<Decorator> and <SubTree> do)")
        return el.tag

    def node(self, el: _Element, scope: _Scope, ancestors: tuple[str, ...], depth: int = 0) -> BtNode:
        if depth > MAX_DEPTH:
            raise self.fail(el, f"the tree is nested deeper than {MAX_DEPTH} levels")
        self.count += 1
        if self.count > MAX_NODES:
            raise self.fail(el, f"the tree expands to more than {MAX_NODES} nodes (SubTrees are copied in place)")
        kind = self.kind(el)
        if kind in UNSUPPORTED_BUILTINS:
            raise self.fail(el, f"{kind} is a BehaviorTree.CPP node outside the supported subset")
        n = len(el.children)
        if kind == "SubTree" or (kind not in CONTROLS and kind not in DECORATORS):
            if n:
                what = "a SubTree" if kind == "SubTree" else f"{kind!r} is not a built-in control or decorator and"
                raise self.fail(el, f"{what} cannot have children (has {n})")
        elif kind in DECORATORS and n != 1:
            raise self.fail(el, f"{kind} must have exactly 1 child, has {n}")
        elif kind in CONTROLS:
            want: tuple[int, ...] | None = {"IfThenElse": (2, 3), "WhileDoElse": (2, 3)}.get(kind)
            if kind.startswith("Switch"):
                want = (int(kind[-1]) + 1,)
            if n == 0 or (want and n not in want):
                raise self.fail(el, f"{kind} must have {' or '.join(map(str, want or ('1 or more',)))} "
                                f"children, has {n}")
        if kind == "SubTree":
            return self.subtree(el, scope, ancestors, depth)
        for port in REQUIRED_PORTS.get(kind, ()):
            if port not in el.attrs:
                raise self.fail(el, f"{kind} {el.attrs.get('name', kind)!r} needs the port {port!r}")
        attrs: dict[str, str] = {}
        for a, v in el.attrs.items():
            if a in ("ID", "name"):
                continue
            if a in CONDITION_ATTRS or a in SCRIPT_PORTS.get(kind, ()):
                attrs[a] = self.script(el, a, scope)
            elif kind == "SetBlackboard" and a == "output_key" and not _is_pointer(v):
                if not _NAME.match(v.removeprefix("@")):
                    raise self.fail(el, f"output_key={v!r} is not a blackboard name")
                attrs[a] = scope.resolve(v)
            elif _is_pointer(v) and a[:1].isalpha():  # a port (BehaviorTree.CPP: IsAllowedPortName)
                attrs[a] = self.pointer(el, a, v, scope)
            else:
                attrs[a] = v
        bt = BtNode(kind, el.attrs.get("name", kind), attrs, [], "", el.file, el.line)
        bt.children = [self.node(c, scope, ancestors, depth + 1) for c in el.children]  # paths: by _paths
        return bt

    def subtree(self, el: _Element, scope: _Scope, ancestors: tuple[str, ...], depth: int) -> BtNode:
        tid = el.attrs["ID"]
        if tid not in self.lib.trees:
            raise self.fail(el, f"<SubTree ID={tid!r}>: no tree with this ID (trees: {', '.join(sorted(self.lib.trees))})")
        if tid in ancestors:
            raise self.fail(el, f"<SubTree ID={tid!r}>: the tree includes itself ({' -> '.join(ancestors + (tid,))})")
        name = el.attrs.get("name", tid)
        if "__shared_blackboard" in el.attrs:
            raise self.fail(el, f"<SubTree ID={tid!r}>: __shared_blackboard is BehaviorTree.CPP v3; v4 writes "
                            "_autoremap=\"true\"")
        auto_v = el.attrs.get("_autoremap", "false")
        if auto_v not in ("true", "false", "1", "0"):
            raise self.fail(el, f"_autoremap={auto_v!r}: expected true or false")
        autoremap = auto_v in ("true", "1")
        ports = {a: v for a, v in el.attrs.items()
                 if a[:1].isalpha() and a not in ("ID", "name")}
        for p, default in self.lib.subtree_ports.get(tid, {}).items():
            if p not in ports and not autoremap:
                if default is None:
                    raise self.fail(el, f"<SubTree ID={tid!r}>: the model's mandatory port {p!r} is not remapped")
                ports[p] = default
        prefix = self.unique_prefix(scope, name)
        remap: dict[str, str] = {}
        literals: dict[str, str] = {}
        for p, v in ports.items():
            if not _NAME.match(p):
                raise self.fail(el, f"port {p!r} is not a blackboard name")
            if v == "{=}" or _is_pointer(v):
                remap[p] = self.pointer(el, p, v, scope)[1:-1]
            else:   # the subtree's own entry, also under _autoremap (getEntry looks in its storage first)
                literals[p] = v
                remap[p] = f"{prefix}.{p}"
        inner = _Scope(scope, prefix, remap, autoremap)
        attrs = {"ID": tid}
        for a in CONDITION_ATTRS:
            if a in el.attrs:
                attrs[a] = self.script(el, a, scope)  # the SubTree node runs them on the parent's blackboard
        if literals:
            init = "; ".join(f"{inner.resolve(p)} := {self.literal(el, p, v)}" for p, v in literals.items())
            parse_script(init, el.file, el.line)
            attrs["_init"] = init
        bt = BtNode("SubTree", name, attrs, [], "", el.file, el.line)
        root = self.lib.trees[tid].children[0]
        bt.children = [self.node(root, inner, ancestors + (tid,), depth + 1)]
        return bt

    def literal(self, el: _Element, port: str, v: str) -> str:
        """A literal port value as a script literal (BehaviorTree.CPP stores ints as ints, other text as text)."""
        if re.fullmatch(r"-?\d+", v):  # std::from_chars: no sign but '-', no spaces
            i = int(v)
            if not INT_MIN <= i <= INT_MAX:
                raise self.fail(el, f"port {port}={v!r}: outside {INT_MIN}..{INT_MAX}")
            return str(i)
        if v in ("true", "false"):
            return v
        # what std::from_chars reads as a double (BehaviorTree.CPP then stores a double)
        if re.fullmatch(r"-?((\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|inf|infinity|nan(\([A-Za-z0-9_]*\))?)", v, re.I):
            raise self.fail(el, f"port {port}={v!r}: a real number, outside the subset (ints only)")
        if "'" in v:
            raise self.fail(el, f"port {port}={v!r}: a quote cannot be in a string value")
        return f"'{v}'"

    def unique_prefix(self, scope: _Scope, name: str) -> str:
        seg = re.sub(r"[^A-Za-z0-9_]", "_", name) or "_"
        if seg[0].isdigit():
            seg = "_" + seg
        base = f"{scope.prefix}.{seg}" if scope.prefix else seg
        prefix, i = base, 2
        while prefix in self.prefixes:
            prefix, i = f"{base}_{i}", i + 1
        self.prefixes.add(prefix)
        return prefix


def _paths(node: BtNode, path: str) -> None:
    """Set ``path`` on the node and its descendants; ``[i]`` (1-based) tells siblings with one name apart."""
    node.path = path
    names = [c.name for c in node.children]
    seen: dict[str, int] = {}
    for c in node.children:
        if names.count(c.name) > 1:
            seen[c.name] = seen.get(c.name, 0) + 1
            _paths(c, f"{path}/{c.name}[{seen[c.name]}]")
        else:
            _paths(c, f"{path}/{c.name}")


def load_tree(path: Path, main: str | None = None) -> BtNode:
    """The main tree of ``path`` (and its includes), every SubTree expanded in place: the root node.

    main : the tree ID to run; default the file's ``main_tree_to_execute``, else its only tree.
    The root node's path is ``<tree ID>/<root name>``. BehaviourError ("file:line: ...") on anything malformed
    or outside the subset; files are named as given (relative to the main file's folder for includes).
    """
    path = Path(path)
    lib = _Library()
    lib.load(path, str(path), ())
    main_id = main or lib.main_attr
    if main_id is None:
        if len(lib.trees) != 1:
            raise BehaviourError(str(path), 1, "no main tree: set main_tree_to_execute or [behaviour] main "
                                 f"(trees: {', '.join(sorted(lib.trees)) or 'none'})")
        main_id = next(iter(lib.trees))
    if main_id not in lib.trees:
        raise BehaviourError(str(path), 1, f"no tree {main_id!r} (trees: {', '.join(sorted(lib.trees)) or 'none'})")
    ex = _Expander(lib)
    root = ex.node(lib.trees[main_id].children[0], _Scope(), (main_id,))
    _paths(root, f"{main_id}/{root.name}")
    return root
