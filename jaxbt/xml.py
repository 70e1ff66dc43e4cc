"""BehaviorTree.CPP v4 XML in and out: the format Groot2 edits.

`load(path_or_text, leaves=...)` reads `<root BTCPP_format="4">` files (several
`<BehaviorTree ID=...>`, `main_tree_to_execute`, `<include path=...>` relative to the including
file, `<TreeNodesModel>`) into a jaxbt tree; `dump(tree)` writes one back, with a
`<TreeNodesModel>` declaring every custom node so Groot2 opens it. Application leaves come from
`leaves`: ID -> factory(attributes) (factory(attributes, children) for a custom node with
children), attributes being the node's XML attributes with `name` and with blackboard ports
`{key}` resolved through SubTree remapping. `registry(tree)` builds that mapping from a tree in
memory, so `load(dump(tree), leaves=registry(tree))` rebuilds it.

The standard library, with BT.CPP v4's semantics (one tick = one `executeTick` of the root;
millisecond ports become ticks at `tick_period_ms`: k = ceil(msec / period)):

| BT.CPP ID | jaxbt | notes |
|---|---|---|
| Sequence | Sequence(memory=True) | resumes the running child, restarts after a failure |
| ReactiveSequence | Sequence(memory=False) | |
| SequenceWithMemory | SequenceWithMemory | keeps its cursor after a failure and a halt |
| Fallback | Fallback(memory=True) | |
| ReactiveFallback | Fallback(memory=False) | |
| Parallel (success_count, failure_count) | ParallelMemory | finished children wait; -1 = all |
| ParallelAll (max_failures) | ParallelMemory(wait_all=True) | |
| IfThenElse | IfThenElse(memory=True) | |
| WhileDoElse | IfThenElse(memory=False) | (1) |
| Inverter, ForceSuccess, ForceFailure | same names | |
| KeepRunningUntilFailure | SuccessIsRunning | |
| Repeat (num_cycles) | Repeat(n); -1: SuccessIsRunning | (2) |
| RetryUntilSuccessful (num_attempts) | Retry(n); -1: FailureIsRunning | (2) |
| RunOnce (then_skip="false") | RunOnce | then_skip="true" needs SKIPPED: refused |
| Timeout (msec) | TimeLimit(k) | child ticked k ticks, FAILURE on the next |
| Delay (delay_msec) | Sequence(memory)[Repeat(AlwaysSuccess, k+1), child] | child from tick k |
| Sleep (msec) | Repeat(AlwaysSuccess, k+1) | |
| AlwaysSuccess, AlwaysFailure | Action | |
| UnsetBlackboard (key) | Forget | |
| SubTree (ID, ports, _autoremap) | SubTree | ports remapped at load time |

(1) A condition child that returns RUNNING halts the running branch (BT.CPP leaves it paused).
(2) A child that succeeds (Repeat) or fails (Retry) after being RUNNING is ticked again within
the same tick by BT.CPP; jaxbt starts its next run on the next tick. Children that finish on
their first tick (conditions, instant actions) behave identically.

jaxbt kinds BT.CPP lacks are written as custom nodes declared in the model: ParallelThreshold
(Parallel), TimeoutTicks (Timeout), Guard, IsKnown, the XIsY remaps. Learning nodes are custom
nodes (LearningAction a leaf, LearningControl a control) whose spaces are ports. Anything else
(Script, pre/post-condition attributes, Switch, unknown IDs, ...) is refused with the file, line
and ID. Untrusted input is safe: the standard library's expat with DOCTYPE declarations refused
(so no entity of any kind is declared, expanded or fetched), bounded size, depth and element
count, and every failure raised as one XMLError.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import weakref
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any
from xml.parsers import expat
from xml.sax.saxutils import quoteattr

from jaxbt import kinds
from jaxbt import nodes as n
from jaxbt.errors import TreeError
from jaxbt.status import FAILURE, SUCCESS

MAX_BYTES = 16 * 1024 * 1024
MAX_DEPTH = 256
MAX_ELEMENTS = 200_000
MAX_INCLUDE_DEPTH = 16

Factory = Callable[..., n.Node]

# The XML ID each custom node was loaded under, so dump writes a loaded tree's own IDs back.
_LOADED_IDS: weakref.WeakKeyDictionary[n.Node, str] = weakref.WeakKeyDictionary()


class XMLError(TreeError):
    """A BT.CPP XML file could not be read: names the file, line and node ID."""

    def __init__(self, file: str, line: int | None, node_id: str | None, message: str) -> None:
        where = file if line is None else f"{file}:{line}"
        if node_id:
            where += f" <{node_id}>"
        self.file, self.line, self.node_id = file, line, node_id
        super().__init__(where, message)


# ---------------------------------------------------------------- safe parsing


@dataclasses.dataclass
class _El:
    tag: str
    attrs: dict[str, str]
    line: int
    file: str
    children: list[_El] = dataclasses.field(default_factory=list)


class _RefusedError(Exception):
    pass


def _parse(data: bytes, file: str) -> _El:
    if len(data) > MAX_BYTES:
        raise XMLError(file, None, None, f"file is larger than {MAX_BYTES} bytes")
    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    stack: list[_El] = []
    top: list[_El] = []
    count = [0]

    def refuse(*_: Any) -> None:
        raise _RefusedError("DOCTYPE/entity declarations are not allowed")

    def start(tag: str, attrs: dict[str, str]) -> None:
        count[0] += 1
        if len(stack) >= MAX_DEPTH:
            raise _RefusedError(f"elements nested deeper than {MAX_DEPTH}")
        if count[0] > MAX_ELEMENTS:
            raise _RefusedError(f"more than {MAX_ELEMENTS} elements")
        el = _El(tag, dict(attrs), parser.CurrentLineNumber, file)
        (stack[-1].children if stack else top).append(el)
        stack.append(el)

    def end(tag: str) -> None:
        stack.pop()

    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    parser.UnparsedEntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(data, True)
    except expat.ExpatError as e:
        raise XMLError(file, e.lineno, None,
                       f"malformed XML: {expat.ErrorString(e.code)}") from None
    except _RefusedError as e:
        raise XMLError(file, parser.CurrentLineNumber, None, str(e)) from None
    except (ValueError, RecursionError) as e:
        raise XMLError(file, None, None, f"unreadable XML: {e}") from None
    if not top:
        raise XMLError(file, None, None, "no root element")
    return top[0]


# ---------------------------------------------------------------- loading


def always_success(obs: Mapping[str, Any], bb: Mapping[str, Any]) -> n.ActionResult:
    """AlwaysSuccess's function (dump recognises it)."""
    return n.act(SUCCESS)


def always_failure(obs: Mapping[str, Any], bb: Mapping[str, Any]) -> n.ActionResult:
    """AlwaysFailure's function (dump recognises it)."""
    return n.act(FAILURE)


def key(value: str) -> str | None:
    """The blackboard key of a port value written `{key}`, else None."""
    m = re.fullmatch(r"\{(.+)\}", value.strip())
    return m.group(1) if m else None


_SCRIPTING = {"_skipIf", "_successIf", "_failureIf", "_while", "_onSuccess", "_onFailure",
              "_onHalted", "_post"}
_REFUSED = {
    "Script": "Script expressions are not supported",
    "ScriptCondition": "Script expressions are not supported",
    "Precondition": "Script expressions are not supported",
    "SetBlackboard": "SetBlackboard writes string values jaxbt's typed blackboard cannot hold",
    "AsyncSequence": "AsyncSequence is not supported",
    "AsyncFallback": "AsyncFallback is not supported",
    "Switch2": "Switch nodes are not supported", "Switch3": "Switch nodes are not supported",
    "Switch4": "Switch nodes are not supported", "Switch5": "Switch nodes are not supported",
    "Switch6": "Switch nodes are not supported",
}
_GENERIC = {"Action", "Condition", "Control", "Decorator"}
_META = {"name", "_description", "_uid", "_fullpath"}
_EXT_MAPS = {c.__name__: c for c in (n.RunningIsFailure, n.RunningIsSuccess,
                                      n.FailureIsSuccess, n.FailureIsRunning,
                                      n.SuccessIsFailure, n.SuccessIsRunning)}


@dataclasses.dataclass
class _Scope:
    remap: dict[str, str]
    autoremap: bool
    prefix: str
    parent: _Scope | None

    def resolve(self, value: str) -> str:
        k = key(value)
        if k is None:
            return value
        if k.startswith("@"):
            return "{" + k[1:] + "}"
        if k in self.remap:
            return self.remap[k]
        if self.parent is not None and self.autoremap:
            return self.parent.resolve(value)
        return "{" + self.prefix + k + "}"


@dataclasses.dataclass
class _Model:
    kind: str
    ports: dict[str, str | None]  # name -> default


class _Loader:
    def __init__(self, leaves: Mapping[str, Factory], tick_period_ms: float | None) -> None:
        self.leaves = dict(leaves)
        self.period = tick_period_ms
        self.trees: dict[str, _El] = {}
        self.models: dict[str, _Model] = {}
        self.main: str | None = None
        self.instances: dict[str, int] = {}
        self.files: set[str] = set()
        self.file = "<text>"

    # ------------------------------------------------------------ documents

    def document(self, data: bytes, file: str, base: Path, depth: int) -> None:
        root = _parse(data, file)
        if root.tag != "root":
            raise XMLError(file, root.line, None,
                           f"the root element must be <root>, got <{root.tag}>")
        fmt = root.attrs.get("BTCPP_format", "4")
        if fmt != "4":
            raise XMLError(file, root.line, None,
                           f"only BTCPP_format=\"4\" is supported, got {fmt!r}")
        if depth == 0:
            self.main = root.attrs.get("main_tree_to_execute")
            self.file = file
        for el in root.children:
            if el.tag == "include":
                self.include(el, base, depth)
            elif el.tag == "BehaviorTree":
                tree_id = el.attrs.get("ID")
                if not tree_id:
                    raise XMLError(file, el.line, None, "<BehaviorTree> needs an ID")
                if tree_id in self.trees:
                    raise XMLError(file, el.line, tree_id, "BehaviorTree ID defined twice")
                if len(el.children) != 1:
                    raise XMLError(file, el.line, tree_id,
                                   f"a BehaviorTree has exactly one child, got {len(el.children)}")
                self.trees[tree_id] = el
            elif el.tag == "TreeNodesModel":
                self.model(el)
            else:
                raise XMLError(file, el.line, el.tag, f"unexpected <{el.tag}> under <root>")

    def include(self, el: _El, base: Path, depth: int) -> None:
        if "ros_pkg" in el.attrs:
            raise XMLError(el.file, el.line, "include", "ros_pkg includes are not supported")
        rel = el.attrs.get("path")
        if not rel:
            raise XMLError(el.file, el.line, "include", "<include> needs a path")
        if depth + 1 > MAX_INCLUDE_DEPTH:
            raise XMLError(el.file, el.line, "include", "includes nested too deeply")
        path = (base / rel).resolve()
        if str(path) in self.files:
            raise XMLError(el.file, el.line, "include", f"{rel} is included twice (a cycle?)")
        self.files.add(str(path))
        try:
            data = path.read_bytes()
        except OSError as e:
            raise XMLError(el.file, el.line, "include", f"cannot read {rel}: {e}") from None
        self.document(data, str(path), path.parent, depth + 1)

    def model(self, el: _El) -> None:
        for m in el.children:
            node_id = m.attrs.get("ID")
            if m.tag not in _GENERIC | {"SubTree"} or not node_id:
                raise XMLError(m.file, m.line, m.attrs.get("ID"),
                               f"TreeNodesModel entries are <Action|Condition|Control|"
                               f"Decorator|SubTree ID=...>, got <{m.tag}>")
            ports = {}
            for p in m.children:
                if (p.tag not in ("input_port", "output_port", "inout_port")
                        or "name" not in p.attrs):
                    raise XMLError(p.file, p.line, node_id, f"bad port declaration <{p.tag}>")
                ports[p.attrs["name"]] = p.attrs.get("default")
            self.models[node_id] = _Model(m.tag, ports)

    # ------------------------------------------------------------ nodes

    def tree(self, main: str | None) -> n.Node:
        tree_id = main or self.main
        if tree_id is None:
            if len(self.trees) != 1:
                raise XMLError(self.file, None, None,
                               f"{len(self.trees)} BehaviorTrees and no main_tree_to_execute: "
                               f"pass main= one of {sorted(self.trees)}")
            tree_id = next(iter(self.trees))
        if tree_id not in self.trees:
            raise XMLError(self.file, None, tree_id, f"no BehaviorTree with ID {tree_id!r}")
        el = self.trees[tree_id]
        return self.node(el.children[0], _Scope({}, False, "", None), (tree_id,))

    def ticks(self, el: _El, node_id: str, port: str, value: str) -> int:
        if self.period is None:
            raise XMLError(el.file, el.line, node_id,
                           f"{port} is in milliseconds: pass tick_period_ms to load")
        ms = self.int_port(el, node_id, port, value)
        if ms <= 0:
            raise XMLError(el.file, el.line, node_id, f"{port} must be > 0, got {ms}")
        return max(1, math.ceil(ms / self.period - 1e-9))

    def int_port(self, el: _El, node_id: str, port: str, value: str) -> int:
        try:
            return int(value)
        except ValueError:
            raise XMLError(el.file, el.line, node_id,
                           f"port {port}={value!r} must be an integer (blackboard values "
                           "are not supported here)") from None

    def node(self, el: _El, scope: _Scope, stack: tuple[str, ...]) -> n.Node:
        tag, attrs = el.tag, dict(el.attrs)
        if tag in _GENERIC:
            if "ID" not in attrs:
                raise XMLError(el.file, el.line, tag, f"<{tag}> needs an ID")
            node_id = attrs.pop("ID")
        elif tag == "SubTree":
            node_id = "SubTree"
        else:
            node_id = tag
        scripted = sorted(set(attrs) & _SCRIPTING)
        if scripted:
            raise XMLError(el.file, el.line, node_id,
                           f"script attributes {scripted} are not supported")
        try:
            return self._node(el, node_id, attrs, scope, stack)
        except XMLError:
            raise
        except TreeError as e:
            raise XMLError(el.file, el.line, node_id, e.message) from None

    def _node(self, el: _El, node_id: str, attrs: dict[str, str], scope: _Scope,
              stack: tuple[str, ...]) -> n.Node:
        named = {"name": attrs["name"]} if "name" in attrs else {}
        if node_id == "SubTree":
            return self.subtree(el, attrs, scope, stack)
        if node_id in self.leaves:
            return self.custom(el, node_id, attrs, scope, stack)
        if node_id in _REFUSED:
            raise XMLError(el.file, el.line, node_id, _REFUSED[node_id])
        builtin = _BUILTINS.get(node_id)
        if builtin is None:
            hint = (" (declared in TreeNodesModel but missing from leaves)"
                    if node_id in self.models else "")
            raise XMLError(el.file, el.line, node_id,
                           f"unknown node ID {node_id!r}: not in the standard library and not "
                           f"in leaves{hint}")
        arity, ports, build = builtin
        extra = sorted(set(attrs) - set(ports) - _META)
        if extra:
            raise XMLError(el.file, el.line, node_id, f"unknown ports {extra}")
        kids = [self.node(c, scope, stack) for c in el.children]
        if arity == 0 and kids:
            raise XMLError(el.file, el.line, node_id, "takes no children")
        if arity == 1 and len(kids) != 1:
            raise XMLError(el.file, el.line, node_id,
                           f"a decorator takes exactly one child, got {len(kids)}")
        if arity == -1 and not kids:
            raise XMLError(el.file, el.line, node_id, "a control node needs children")
        values = {p: scope.resolve(attrs[p]) if p in attrs else default
                  for p, default in ports.items()}
        return build(self, el, node_id, kids, values, named)

    def subtree(self, el: _El, attrs: dict[str, str], scope: _Scope,
                stack: tuple[str, ...]) -> n.Node:
        tree_id = attrs.pop("ID", None)
        if not tree_id:
            raise XMLError(el.file, el.line, "SubTree", "<SubTree> needs an ID")
        if tree_id not in self.trees:
            raise XMLError(el.file, el.line, tree_id, f"no BehaviorTree with ID {tree_id!r}")
        if tree_id in stack:
            raise XMLError(el.file, el.line, tree_id, "a SubTree includes itself")
        if el.children:
            raise XMLError(el.file, el.line, tree_id, "<SubTree> takes no children")
        name = attrs.pop("name", tree_id)
        auto = attrs.pop("_autoremap", "false").lower()
        if auto not in ("true", "false", "1", "0"):
            raise XMLError(el.file, el.line, tree_id, "_autoremap must be true or false")
        for meta in _META:
            attrs.pop(meta, None)
        remap = {}
        for port, value in attrs.items():
            if value.strip() == "{=}":
                value = "{" + port + "}"
            remap[port] = scope.resolve(value)
        self.instances[tree_id] = count = self.instances.get(tree_id, 0) + 1
        prefix = f"{tree_id}/" if count == 1 else f"{tree_id}[{count}]/"
        inner = _Scope(remap, auto in ("true", "1"), prefix, scope)
        body = self.trees[tree_id].children[0]
        return n.SubTree(name, self.node(body, inner, stack + (tree_id,)))

    def custom(self, el: _El, node_id: str, attrs: dict[str, str], scope: _Scope,
               stack: tuple[str, ...]) -> n.Node:
        model = self.models.get(node_id)
        ports = {k: v for k, v in attrs.items() if k not in _META}
        if model is not None:
            extra = sorted(set(ports) - set(model.ports))
            if extra:
                raise XMLError(el.file, el.line, node_id,
                               f"ports {extra} are not declared in its TreeNodesModel")
            for p, default in model.ports.items():
                if p not in ports and default is not None:
                    ports[p] = default
        values = {k: scope.resolve(v) for k, v in ports.items()}
        values["name"] = attrs.get("name", node_id)
        kids = [self.node(c, scope, stack) for c in el.children]
        factory = self.leaves[node_id]
        try:
            node = factory(values, kids) if kids else factory(values)
        except XMLError:
            raise
        except TreeError as e:
            raise XMLError(el.file, el.line, node_id, e.message) from None
        except Exception as e:
            raise XMLError(el.file, el.line, node_id,
                           f"leaves[{node_id!r}] failed: {type(e).__name__}: {e}") from e
        if not isinstance(node, n.Node):
            raise XMLError(el.file, el.line, node_id,
                           f"leaves[{node_id!r}] returned {type(node).__name__}, not a Node")
        _LOADED_IDS.setdefault(node, node_id)
        return node


def _seq(memory: bool) -> Any:
    return lambda ld, el, i, kids, v, named: n.Sequence(kids, memory=memory, **named)


def _fb(memory: bool) -> Any:
    return lambda ld, el, i, kids, v, named: n.Fallback(kids, memory=memory, **named)


def _map(cls: type) -> Any:
    return lambda ld, el, i, kids, v, named: cls(kids[0], **named)


def _repeat(ld: _Loader, el: _El, i: str, kids: list, v: dict, named: dict) -> n.Node:
    port = "num_cycles" if i == "Repeat" else "num_attempts"
    count = ld.int_port(el, i, port, v[port])
    if count == -1:
        cls = n.SuccessIsRunning if i == "Repeat" else n.FailureIsRunning
        return cls(kids[0], **named)
    if count < 1:
        raise XMLError(el.file, el.line, i, f"{port} must be -1 or >= 1, got {count}")
    return (n.Repeat if i == "Repeat" else n.Retry)(kids[0], count, **named)


def _parallel(ld: _Loader, el: _El, i: str, kids: list, v: dict, named: dict) -> n.Node:
    if i == "ParallelAll":
        return kinds.ParallelMemory(
            kids, failure_count=ld.int_port(el, i, "max_failures", v["max_failures"]),
            wait_all=True, **named)
    return kinds.ParallelMemory(
        kids, ld.int_port(el, i, "success_count", v["success_count"]),
        ld.int_port(el, i, "failure_count", v["failure_count"]), **named)


def _run_once(ld: _Loader, el: _El, i: str, kids: list, v: dict, named: dict) -> n.Node:
    if v["then_skip"].lower() not in ("false", "0"):
        raise XMLError(el.file, el.line, i, 'RunOnce with then_skip="true" returns SKIPPED, '
                       'which jaxbt has no status for: write then_skip="false"')
    return kinds.RunOnce(kids[0], **named)


def _delay(ld: _Loader, el: _El, i: str, kids: list, v: dict, named: dict) -> n.Node:
    k = ld.ticks(el, i, "delay_msec", v["delay_msec"])
    wait = n.Repeat(n.Action("wait", always_success), k + 1, name=f"wait {k} ticks")
    return n.Sequence([wait, kids[0]], memory=True, name=named.get("name", "Delay"))


def _sleep(ld: _Loader, el: _El, i: str, kids: list, v: dict, named: dict) -> n.Node:
    k = ld.ticks(el, i, "msec", v["msec"])
    return n.Repeat(n.Action("wait", always_success), k + 1, name=named.get("name", "Sleep"))


def _guard(el: _El, kids: list, named: dict) -> n.Node:
    if len(kids) != 2:
        raise XMLError(el.file, el.line, "Guard", f"takes (condition, child), got {len(kids)}")
    return n.Guard(kids[0], kids[1], **named)


def _entry(value: str) -> str:
    return key(value) or value


# ID -> (children: 0 none, 1 one, -1 some; ports with defaults; builder)
_BUILTINS: dict[str, tuple[int, dict[str, str | None], Any]] = {
    "Sequence": (-1, {}, _seq(True)),
    "ReactiveSequence": (-1, {}, _seq(False)),
    "SequenceWithMemory": (-1, {}, lambda ld, el, i, k, v, nm: kinds.SequenceWithMemory(k, **nm)),
    "Fallback": (-1, {}, _fb(True)),
    "ReactiveFallback": (-1, {}, _fb(False)),
    "Parallel": (-1, {"success_count": "-1", "failure_count": "1"}, _parallel),
    "ParallelAll": (-1, {"max_failures": "1"}, _parallel),
    "IfThenElse": (-1, {}, lambda ld, el, i, k, v, nm: kinds.IfThenElse(k, True, **nm)),
    "WhileDoElse": (-1, {}, lambda ld, el, i, k, v, nm: kinds.IfThenElse(k, False, **nm)),
    "Inverter": (1, {}, _map(n.Inverter)),
    "ForceSuccess": (1, {}, _map(n.ForceSuccess)),
    "ForceFailure": (1, {}, _map(n.ForceFailure)),
    "KeepRunningUntilFailure": (1, {}, _map(n.SuccessIsRunning)),
    "Repeat": (1, {"num_cycles": None}, _repeat),
    "RetryUntilSuccessful": (1, {"num_attempts": None}, _repeat),
    "RunOnce": (1, {"then_skip": "true"}, _run_once),
    "Timeout": (1, {"msec": None}, lambda ld, el, i, k, v, nm: kinds.TimeLimit(
        k[0], ld.ticks(el, i, "msec", v["msec"]), **nm)),
    "Delay": (1, {"delay_msec": None}, _delay),
    "Sleep": (0, {"msec": None}, _sleep),
    "AlwaysSuccess": (0, {}, lambda ld, el, i, k, v, nm: n.Action(
        nm.get("name", "AlwaysSuccess"), always_success)),
    "AlwaysFailure": (0, {}, lambda ld, el, i, k, v, nm: n.Action(
        nm.get("name", "AlwaysFailure"), always_failure)),
    "UnsetBlackboard": (0, {"key": None}, lambda ld, el, i, k, v, nm: n.Forget(
        _entry(v["key"]), **nm)),
    # jaxbt's own kinds, written by dump
    "ParallelThreshold": (-1, {"threshold": None}, lambda ld, el, i, k, v, nm: n.Parallel(
        k, ld.int_port(el, i, "threshold", v["threshold"]), **nm)),
    "TimeoutTicks": (1, {"ticks": None}, lambda ld, el, i, k, v, nm: n.Timeout(
        k[0], ld.int_port(el, i, "ticks", v["ticks"]), **nm)),
    "Guard": (-1, {}, lambda ld, el, i, k, v, nm: _guard(el, k, nm)),
    "IsKnown": (0, {"entry": None}, lambda ld, el, i, k, v, nm: n.IsKnown(
        _entry(v["entry"]), **nm)),
    **{name: (1, {}, _map(cls)) for name, cls in _EXT_MAPS.items()
       if cls is not n.SuccessIsRunning},
}


def load(source: str | bytes | os.PathLike, leaves: Mapping[str, Factory] | None = None,
         tick_period_ms: float | None = None, main: str | None = None,
         base_dir: str | os.PathLike | None = None) -> n.Node:
    """Read a BT.CPP v4 XML tree (a path, or the text itself) into a jaxbt tree.

    `leaves` maps custom node IDs to factories; `tick_period_ms` converts Timeout, Delay and
    Sleep milliseconds to ticks; `main` picks the tree when the file names none; includes in
    text are resolved against `base_dir` (default: the working directory)."""
    if isinstance(source, bytes):
        data, file, base = source, "<text>", Path(base_dir or ".")
    elif isinstance(source, str) and source.lstrip().startswith("<"):
        data, file, base = source.encode(), "<text>", Path(base_dir or ".")
    else:
        path = Path(source)
        try:
            data = path.read_bytes()
        except OSError as e:
            raise XMLError(str(path), None, None, f"cannot read: {e}") from None
        file, base = str(path), path.resolve().parent
    loader = _Loader(leaves or {}, tick_period_ms)
    loader.document(data, file, base, 0)
    return loader.tree(main)


# ---------------------------------------------------------------- dumping


def _sanitize(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_]", "_", name) or "_"
    return "_" + s if s[0].isdigit() else s


def _is_custom(node: n.Node) -> bool:
    if isinstance(node, n.Action) and node.fn in (always_success, always_failure):
        return False
    return isinstance(node, (n.Condition, n.Action, n.Remember, n.LearningNode))


def custom_ids(tree: n.Node) -> dict[int, str]:
    """The ID dump gives each custom node (by id(node)): the ID it was loaded under, else its
    sanitised name; made unique."""
    out: dict[int, str] = {}
    used: dict[str, int] = {}
    for node in n.iter_nodes(tree):
        if not _is_custom(node) or id(node) in out:
            continue
        base = _LOADED_IDS.get(node) or _sanitize(node.name)
        used[base] = used.get(base, 0) + 1
        out[id(node)] = base if used[base] == 1 else f"{base}_{used[base]}"
    return out


def _custom_nodes(tree: n.Node) -> list[n.Node]:
    seen: dict[int, n.Node] = {}
    stack = [tree]
    while stack:  # learning actions' own actions are not part of the XML
        node = stack.pop()
        if _is_custom(node):
            seen.setdefault(id(node), node)
        if not isinstance(node, n.LearningAction):
            stack.extend(reversed(node.children))
    return list(seen.values())


def registry(tree: n.Node) -> dict[str, Factory]:
    """A `leaves` mapping that rebuilds `tree`'s custom nodes (the very same objects; learning
    control nodes around the children loaded for them)."""
    ids = custom_ids(tree)
    out: dict[str, Factory] = {}
    for node in _custom_nodes(tree):
        if isinstance(node, n.LearningControl):
            out[ids[id(node)]] = lambda attrs, children, node=node: n.LearningControl(
                node.name, children, node.observation, node.masks, node.memory)
        else:
            out[ids[id(node)]] = lambda attrs, node=node: node
    return out


def _spaces(node: n.LearningNode) -> dict[str, str]:
    from jaxbt.learning import action_space, observation_space

    return {"observation_space": str(observation_space(node)),
            "action_space": str(action_space(node))}


class _Dumper:
    def __init__(self, tree: n.Node, tick_period_ms: float | None) -> None:
        self.period = tick_period_ms
        self.ids = custom_ids(tree)
        self.subtrees: dict[int, str] = {}
        self.subtree_ids: set[str] = set()
        self.bodies: list[tuple[str, n.Node]] = []
        self.model: dict[str, tuple[str, dict[str, str]]] = {}

    def element(self, node: n.Node, indent: int) -> list[str]:
        tag, attrs, kids = self.describe(node)
        pad = "  " * indent
        text = "".join(f" {k}={quoteattr(str(v))}" for k, v in attrs.items())
        if not kids:
            return [f"{pad}<{tag}{text}/>"]
        lines = [f"{pad}<{tag}{text}>"]
        for k in kids:
            lines += self.element(k, indent + 1)
        return lines + [f"{pad}</{tag}>"]

    def declare(self, tag: str, kind: str, ports: dict[str, str]) -> None:
        self.model.setdefault(tag, (kind, ports))

    def describe(self, node: n.Node) -> tuple[str, dict[str, Any], tuple[n.Node, ...]]:
        named = {"name": node.name}
        kids = node.children
        if _is_custom(node):
            tag = self.ids[id(node)]
            attrs: dict[str, Any] = dict(named)
            if isinstance(node, n.LearningNode):
                attrs.update(_spaces(node))
            if isinstance(node, n.Remember):
                attrs["entry"] = "{" + node.entry + "}"
            kind = "Condition" if isinstance(node, n.Condition) else (
                "Control" if isinstance(node, n.LearningControl) else "Action")
            self.declare(tag, kind, {p: ("output" if p == "entry" else "input")
                                     for p in attrs if p != "name"})
            return tag, attrs, kids if isinstance(node, n.LearningControl) else ()
        if isinstance(node, n.Action):  # always_success / always_failure
            return ("AlwaysSuccess" if node.fn is always_success else "AlwaysFailure"), named, ()
        if isinstance(node, n.Sequence):
            return ("Sequence" if node.memory else "ReactiveSequence"), named, kids
        if isinstance(node, n.Fallback):
            return ("Fallback" if node.memory else "ReactiveFallback"), named, kids
        if isinstance(node, n.Parallel):
            self.declare("ParallelThreshold", "Control", {"threshold": "input"})
            return "ParallelThreshold", {**named, "threshold": node.threshold}, kids
        if isinstance(node, kinds.ParallelMemory):
            if node.wait_all:
                return "ParallelAll", {**named, "max_failures": node.failure_count}, kids
            return "Parallel", {**named, "success_count": node.success_count,
                                "failure_count": node.failure_count}, kids
        if isinstance(node, kinds.IfThenElse):
            return ("IfThenElse" if node.memory else "WhileDoElse"), named, kids
        if isinstance(node, kinds.SequenceWithMemory):
            return "SequenceWithMemory", named, kids
        if isinstance(node, kinds.RunOnce):
            return "RunOnce", {**named, "then_skip": "false"}, kids
        if isinstance(node, kinds.TimeLimit):
            if self.period is None:
                raise TreeError(node.name, "TimeLimit is written in milliseconds: pass "
                                "tick_period_ms to dump")
            return "Timeout", {**named, "msec": math.floor(node.ticks * self.period)}, kids
        if isinstance(node, (n.Inverter, n.ForceSuccess, n.ForceFailure)):
            return node.kind, named, kids
        if isinstance(node, n.SuccessIsRunning):
            return "KeepRunningUntilFailure", named, kids
        if isinstance(node, n.StatusMap):
            self.declare(node.kind, "Decorator", {})
            return node.kind, named, kids
        if isinstance(node, n.Repeat):
            return "Repeat", {**named, "num_cycles": node.n}, kids
        if isinstance(node, n.Retry):
            return "RetryUntilSuccessful", {**named, "num_attempts": node.n}, kids
        if isinstance(node, n.Timeout):
            self.declare("TimeoutTicks", "Decorator", {"ticks": "input"})
            return "TimeoutTicks", {**named, "ticks": node.ticks}, kids
        if isinstance(node, n.Guard):
            self.declare("Guard", "Control", {})
            return "Guard", named, kids
        if isinstance(node, n.IsKnown):
            self.declare("IsKnown", "Condition", {"entry": "input"})
            return "IsKnown", {**named, "entry": "{" + node.entry + "}"}, ()
        if isinstance(node, n.Forget):
            return "UnsetBlackboard", {**named, "key": node.entry}, ()
        if isinstance(node, n.SubTree):
            return "SubTree", {"ID": self.subtree_id(node), "name": node.name,
                               "_autoremap": "true"}, ()
        raise TreeError(node.name, f"dump cannot write node kind {node.kind}")

    def subtree_id(self, node: n.SubTree) -> str:
        if id(node) not in self.subtrees:
            base, k = node.name, 1
            tree_id = base
            while tree_id in self.subtree_ids:
                k += 1
                tree_id = f"{base}_{k}"
            self.subtree_ids.add(tree_id)
            self.subtrees[id(node)] = tree_id
            self.bodies.append((tree_id, node.child))
        return self.subtrees[id(node)]


def dump(tree: n.Node, tick_period_ms: float | None = None, main: str = "MainTree") -> str:
    """The tree as BT.CPP v4 XML text, sub-trees as their own BehaviorTrees and a
    TreeNodesModel declaring every custom node (their spaces as ports for learning nodes)."""
    d = _Dumper(tree, tick_period_ms)
    d.subtree_ids.add(main)
    blocks = [(main, d.element(tree, 2))]
    i = 0
    while i < len(d.bodies):  # sub-trees found while writing add more bodies
        tree_id, body = d.bodies[i]
        blocks.append((tree_id, d.element(body, 2)))
        i += 1
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<root BTCPP_format="4" main_tree_to_execute={quoteattr(main)}>']
    for tree_id, body in blocks:
        lines.append(f"  <BehaviorTree ID={quoteattr(tree_id)}>")
        lines += body
        lines.append("  </BehaviorTree>")
    lines.append("  <TreeNodesModel>")
    for tag, (kind, ports) in sorted(d.model.items()):
        if not ports:
            lines.append(f"    <{kind} ID={quoteattr(tag)}/>")
            continue
        lines.append(f"    <{kind} ID={quoteattr(tag)}>")
        for p, direction in ports.items():
            lines.append(f"      <{direction}_port name={quoteattr(p)}/>")
        lines.append(f"    </{kind}>")
    lines.append("  </TreeNodesModel>")
    lines.append("</root>")
    return "\n".join(lines) + "\n"
