"""Static check of untrusted code against the allow-list, before any process starts.

A pure function of the source text, so a bad LLM answer is refused (and can be re-asked with the
message) in microseconds. It is the first of two layers: what it cannot know statically, the type
of ``x`` in ``x.attr``, the child checks at run time (see :mod:`lgrl.sandbox.runtime`).
"""

from __future__ import annotations

import ast
import builtins
from dataclasses import dataclass

from lgrl.errors import InvalidOptionError
from lgrl.sandbox.allowlist import (
    ALLOWED_BUILTINS,
    ALLOWED_NODES,
    CONVENTIONAL_ALIASES,
    MODULE_MEMBERS,
    REFUSED_NODE_NAMES,
    TOP_LEVEL_MODULES,
)
from lgrl.sandbox.errors import SandboxError

_NO_LINE = 10**9  # sorts a problem without a line (a missing entry function) after all others

#: Longer sources are refused unparsed: LLM-written reward code is a few hundred lines at most.
MAX_SOURCE_CHARS = 100_000

_UNAVAILABLE_BUILTINS = frozenset(dir(builtins)) - ALLOWED_BUILTINS
_BUILTINS_HINT = ", ".join(sorted(ALLOWED_BUILTINS))
_ONLY_MODULES = "only " + ", ".join(TOP_LEVEL_MODULES)


@dataclass(frozen=True)
class CheckedCode:
    """Source that passed the check, with what the child must prepare to run it."""

    source: str
    entry: str
    label: str
    #: Top-level modules the code imports; the child imports torch only when it is listed here.
    modules: frozenset[str]

    @property
    def uses_torch(self) -> bool:
        return "torch" in self.modules


def check_source(
    source: str, entry: str = "compute_dense_reward", label: str = "reward code"
) -> CheckedCode:
    """Refuse ``source`` with a one-line :class:`SandboxError` unless every construct is allowed.

    The message names the earliest problem and its line (and how many more there are), so it can
    be handed back to the LLM as is.
    """
    if not entry.isidentifier() or entry.startswith("_"):
        raise InvalidOptionError(f"entry {entry!r} must be a public Python function name")
    if len(source) > MAX_SOURCE_CHARS:
        raise SandboxError(
            f"{label} is {len(source)} characters long; the limit is {MAX_SOURCE_CHARS}",
            reason="refused",
        )
    tree = _parse(source, label)
    try:
        problems = _Checker(label).run(tree)
    except RecursionError:
        raise SandboxError(f"{label} is nested too deeply to check", reason="refused") from None
    if not any(isinstance(node, ast.FunctionDef) and node.name == entry for node in tree.body):
        problems.append(
            _Problem(
                _NO_LINE,
                0,
                f"{label} defines no top-level function {entry!r} (define it with 'def {entry}(...):')",
            )
        )
    if problems:
        problems.sort(key=lambda p: (p.line, p.col))
        first = problems[0]
        more = f"; {len(problems) - 1} more problem(s) after it" if len(problems) > 1 else ""
        line = first.line if first.line != _NO_LINE else None
        raise SandboxError(first.message + more, reason="refused", line=line)
    return CheckedCode(source, entry, label, frozenset(_imported_modules(tree)))


def code_filename(label: str) -> str:
    """The file name compiled code carries, so tracebacks can be mapped back to its lines."""
    return f"<{label}>"


def _parse(source: str, label: str) -> ast.Module:
    try:
        return ast.parse(source, filename=code_filename(label))
    except SyntaxError as err:
        raise SandboxError(
            f"{label} line {err.lineno}: syntax error: {err.msg}", reason="refused", line=err.lineno
        ) from None
    except (ValueError, RecursionError, MemoryError) as err:  # null bytes, absurd nesting
        why = (
            f"{type(err).__name__}: {err}"
            if str(err)
            else f"{type(err).__name__} (nested too deeply?)"
        )
        raise SandboxError(f"{label} cannot be parsed: {why}", reason="refused") from None


def _imported_modules(tree: ast.Module) -> set[str]:
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module.split(".")[0])
    return found & set(TOP_LEVEL_MODULES)


@dataclass(frozen=True)
class _Problem:
    line: int
    col: int
    message: str


class _Checker:
    """Collects every problem in a tree (the caller reports the earliest)."""

    def __init__(self, label: str):
        self.label = label
        self.problems: list[_Problem] = []
        #: Names bound by imports -> the dotted path they stand for (a module or a module member).
        self.aliases: dict[str, str] = {}
        self.where: dict[ast.AST, tuple[int, int]] = {}

    def run(self, tree: ast.Module) -> list[_Problem]:
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                self._import(node)
        # Depth-first in source order; the inside of a refused construct is not reported on, and
        # parts without a position of their own (withitem, arguments...) take their parent's.
        stack: list[tuple[ast.AST, int, int]] = [(tree, 0, 0)]
        while stack:
            node, line, col = stack.pop()
            line, col = getattr(node, "lineno", line), getattr(node, "col_offset", col)
            self.where[node] = (line, col)
            if self._node(node):
                children = list(ast.iter_child_nodes(node))
                stack.extend((child, line, col) for child in reversed(children))
        return self.problems

    def _refuse(self, node: ast.AST, what: str) -> None:
        line, col = self.where.get(node) or (
            getattr(node, "lineno", 0),
            getattr(node, "col_offset", 0),
        )
        self.problems.append(_Problem(line, col, f"{self.label} line {line}: {what}"))

    # imports: declarations that bind the sandbox's own module objects

    def _import(self, node: ast.Import | ast.ImportFrom) -> None:
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name not in MODULE_MEMBERS:
                    self._refuse(
                        node, f"import of {alias.name!r} is not allowed ({self._which(alias.name)})"
                    )
                    continue
                bound = alias.asname or alias.name.split(".")[0]
                self._bind(node, bound, alias.name if alias.asname else bound)
            return
        module = node.module or ""
        if node.level:
            self._refuse(node, f"relative imports are not allowed ({_ONLY_MODULES})")
        elif module not in MODULE_MEMBERS:
            self._refuse(node, f"import from {module!r} is not allowed ({self._which(module)})")
        else:
            for alias in node.names:
                if alias.name == "*":
                    self._refuse(
                        node, f"'from {module} import *' is not allowed (import the names you use)"
                    )
                elif alias.name not in MODULE_MEMBERS[module]:
                    self._refuse(
                        node, f"'{module}.{alias.name}' is not allowed ({_members_hint(module)})"
                    )
                else:
                    self._bind(node, alias.asname or alias.name, f"{module}.{alias.name}")

    def _which(self, module: str) -> str:
        if module.split(".")[0] in TOP_LEVEL_MODULES:
            allowed = ", ".join(sorted(MODULE_MEMBERS))
            return f"importable modules: {allowed}"
        return _ONLY_MODULES

    def _bind(self, node: ast.AST, name: str, path: str) -> None:
        if self._bad_name(node, name, binding=True):
            return
        self.aliases[name] = path

    # every node

    def _node(self, node: ast.AST) -> bool:
        """Check one node; False when its whole construct is refused (its inside is skipped)."""
        if type(node) not in ALLOWED_NODES:
            what = REFUSED_NODE_NAMES.get(type(node), f"{type(node).__name__} is not allowed")
            self._refuse(node, what)
            return False
        if isinstance(node, ast.FunctionDef):
            if node.decorator_list:
                self._refuse(node, "decorators are not allowed")
            self._name(node, node.name, binding=True)
        elif isinstance(node, ast.arg):
            self._name(node, node.arg, binding=True)
        elif isinstance(node, ast.Name):
            self._name(node, node.id, binding=not isinstance(node.ctx, ast.Load))
        elif isinstance(node, ast.keyword) and node.arg and node.arg.startswith("_"):
            self._refuse(
                node, f"keyword {node.arg!r} is not allowed (dunder/private names are refused)"
            )
        elif isinstance(node, ast.comprehension) and node.is_async:
            self._refuse(node.target, "async comprehensions are not allowed")
        elif isinstance(node, ast.Attribute):
            self._attribute(node)
        return True

    def _name(self, node: ast.AST, name: str, *, binding: bool) -> None:
        """A name used or bound (assigned, a parameter, a function name) anywhere in the code."""
        if self._bad_name(node, name, binding=binding):
            return
        if name in self.aliases:
            if binding:
                self._refuse(node, f"name {name!r} is bound by an import; choose another name")
        elif name in CONVENTIONAL_ALIASES:
            fix = CONVENTIONAL_ALIASES[name]
            if binding:
                self._refuse(
                    node, f"name {name!r} is reserved for a module ('{fix}'); choose another name"
                )
            else:
                self._refuse(node, f"{name!r} is used but not imported (add '{fix}' at the top)")

    def _bad_name(self, node: ast.AST, name: str, *, binding: bool) -> bool:
        """Refuse private/dunder names and builtins the sandbox lacks; True when refused."""
        if name.startswith("_") and name != "_":
            self._refuse(node, f"name {name!r} is not allowed (dunder/private names are refused)")
        elif name in _UNAVAILABLE_BUILTINS and binding:
            self._refuse(
                node,
                f"name {name!r} is a Python builtin the sandbox does not provide; choose another name",
            )
        elif name in _UNAVAILABLE_BUILTINS:
            self._refuse(
                node, f"name {name!r} is not allowed (builtins available: {_BUILTINS_HINT})"
            )
        else:
            return False
        return True

    def _attribute(self, node: ast.Attribute) -> None:
        if node.attr.startswith("_"):
            self._refuse(
                node,
                f"attribute {node.attr!r} is not allowed (dunder/private attributes are refused)",
            )
            return
        if not isinstance(node.ctx, ast.Load):
            self._refuse(
                node,
                f"assignment to attribute {node.attr!r} is not allowed (use a variable or a dict)",
            )
            return
        base = self._module_path(node.value)
        if base is None:
            return  # an attribute of a value: checked by the child against the value's type
        shown = ast.unparse(node)
        if base not in MODULE_MEMBERS:
            self._refuse(node, f"{shown!r} is not allowed (attributes of {base} are not available)")
        elif node.attr not in MODULE_MEMBERS[base]:
            self._refuse(node, f"{shown!r} is not allowed ({_members_hint(base)})")

    def _module_path(self, expr: ast.expr) -> str | None:
        """The dotted path ``expr`` names when it is an allowed chain from an import, else None."""
        if isinstance(expr, ast.Name):
            return self.aliases.get(expr.id)
        if isinstance(expr, ast.Attribute):
            base = self._module_path(expr.value)
            if base in MODULE_MEMBERS and expr.attr in MODULE_MEMBERS[base]:
                return f"{base}.{expr.attr}"
        return None


def _members_hint(module: str) -> str:
    return f"only the numeric functions and constants of {module} on the sandbox's allow-list are available"
