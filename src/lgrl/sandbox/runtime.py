"""What checked code runs in, inside the child: guarded attributes, proxy modules, few builtins.

The second layer behind the static check. Every ``x.attr`` in the code is compiled as a call to a
guard that looks at the type of ``x``: a state namespace gives its fields, a module proxy its
allow-listed members, an array, tensor, number or container only the attributes listed for its type
in :mod:`lgrl.sandbox.allowlist`; anything else is refused. The modules the code sees are proxies
holding only allow-listed members (so ``np.load`` does not exist there, whatever the static check
did), and ``__builtins__`` is a dict of the allowed builtins plus an ``__import__`` that only hands
out those proxies.
"""

from __future__ import annotations

import ast
import builtins
import importlib
from collections.abc import Callable, Mapping
from types import CodeType, ModuleType

import numpy as np

from lgrl.sandbox.allowlist import (
    ALLOWED_BUILTINS,
    ARRAY_ATTRS,
    DICT_ATTRS,
    LIST_ATTRS,
    MODULE_MEMBERS,
    NUMBER_ATTRS,
    SET_ATTRS,
    STR_ATTRS,
    TENSOR_ATTRS,
    TORCH_RETURN_TYPE_ATTRS,
    TUPLE_ATTRS,
)
from lgrl.sandbox.namespace import AttrNamespace
from lgrl.sandbox.static_check import CheckedCode, code_filename

#: The guard's name in the code's globals; the code cannot name it (private names are refused).
GUARD_NAME = "_lgrl_getattr"


class RuntimeRefusal(Exception):
    """The code reached, while running, something the allow-list does not give it."""


class ModuleProxy:
    """A module as the code sees it: its allow-listed members and nothing else."""

    __slots__ = ("_path", "_members")

    def __init__(self, path: str, members: Mapping[str, object]):
        self._path = path
        self._members = dict(members)

    def member(self, name: str) -> object:
        try:
            return self._members[name]
        except KeyError:
            raise RuntimeRefusal(
                f"{self._path}.{name} is not allowed (only the numeric functions and constants "
                f"of {self._path} on the sandbox's allow-list are available)"
            ) from None

    def __getattr__(self, name: str) -> object:  # used by 'from numpy import x' and the guard
        if name.startswith("_"):
            raise AttributeError(name)
        return self.member(name)

    def __repr__(self) -> str:
        return f"<sandboxed module {self._path}>"


def build_modules(top_level: frozenset[str]) -> dict[str, ModuleProxy]:
    """Proxies for every allow-listed module under ``top_level`` (imports the real ones)."""
    paths = [p for p in MODULE_MEMBERS if p.split(".")[0] in top_level]
    proxies: dict[str, ModuleProxy] = {}
    for path in sorted(paths, key=lambda p: -p.count(".")):  # submodules before their parents
        real: ModuleType = importlib.import_module(path)
        members: dict[str, object] = {}
        for name in MODULE_MEMBERS[path]:
            sub = f"{path}.{name}"
            if sub in MODULE_MEMBERS:
                members[name] = proxies[sub]
            elif hasattr(real, name):  # members this numpy/torch version lacks are just absent
                members[name] = getattr(real, name)
        proxies[path] = ModuleProxy(path, members)
    return proxies


def make_globals(modules: Mapping[str, ModuleProxy]) -> dict[str, object]:
    """The globals the code runs in: restricted builtins, the import hook and the guard."""
    safe_builtins: dict[str, object] = {name: getattr(builtins, name) for name in ALLOWED_BUILTINS}
    safe_builtins["__import__"] = _make_import(modules)
    return {
        "__builtins__": safe_builtins,
        "__name__": "sandboxed",
        GUARD_NAME: make_guard(torch_loaded="torch" in modules),
    }


def compile_guarded(checked: CheckedCode) -> CodeType:
    """Compile checked code with every attribute read routed through the guard."""
    filename = code_filename(checked.label)
    tree = _GuardAttributes().visit(ast.parse(checked.source, filename=filename))
    return compile(ast.fix_missing_locations(tree), filename, "exec", dont_inherit=True)


class _GuardAttributes(ast.NodeTransformer):
    def visit_Attribute(self, node: ast.Attribute) -> ast.AST:
        self.generic_visit(node)
        if not isinstance(node.ctx, ast.Load):  # refused by the static check; never compiled
            raise RuntimeRefusal(f"line {node.lineno}: attribute assignment")
        call = ast.Call(
            func=ast.Name(GUARD_NAME, ast.Load()),
            args=[node.value, ast.Constant(node.attr)],
            keywords=[],
        )
        return ast.copy_location(call, node)


def _make_import(modules: Mapping[str, ModuleProxy]) -> Callable[..., ModuleProxy]:
    def sandbox_import(
        name: str,
        globals: object = None,
        locals: object = None,
        fromlist: object = (),
        level: int = 0,
    ) -> ModuleProxy:
        if level or name not in modules:
            raise RuntimeRefusal(f"import of {name!r} is not allowed")
        return modules[name] if fromlist else modules[name.split(".")[0]]

    return sandbox_import


def make_guard(torch_loaded: bool) -> Callable[[object, str], object]:
    """The attribute guard: ``guard(x, "attr")`` is ``x.attr`` if the allow-list gives it."""
    table: list[tuple[tuple[type, ...], frozenset[str]]] = [
        ((np.ndarray, np.generic), ARRAY_ATTRS),
    ]
    if torch_loaded:
        import torch

        table.append(((torch.Tensor,), TENSOR_ATTRS))
    table += [
        ((bool, int, float, complex), NUMBER_ATTRS),
        ((str,), STR_ATTRS),
        ((list,), LIST_ATTRS),
        ((dict,), DICT_ATTRS),
        ((set, frozenset), SET_ATTRS),
    ]

    def allowed_for(obj: object) -> frozenset[str]:
        if type(obj).__module__ == "torch.return_types":  # (values, indices) of torch.max(...)
            return TORCH_RETURN_TYPE_ATTRS | TUPLE_ATTRS
        for types, names in table:
            if isinstance(obj, types):
                return names
        if isinstance(obj, tuple):
            return TUPLE_ATTRS
        return frozenset()

    def guard(obj: object, name: str) -> object:
        if name.startswith("_"):
            raise RuntimeRefusal(
                f"attribute {name!r} is not allowed (dunder/private attributes are refused)"
            )
        if isinstance(obj, AttrNamespace):
            return obj.field(name)
        if isinstance(obj, ModuleProxy):
            return obj.member(name)
        allowed = allowed_for(obj)
        if name in allowed:
            return getattr(obj, name)
        kind = type(obj).__name__
        if not allowed:
            raise RuntimeRefusal(
                f"attribute {name!r} of {kind} values is not allowed ({kind} values have no allowed attributes)"
            )
        raise RuntimeRefusal(
            f"attribute {name!r} of {kind} values is not allowed (allowed: {', '.join(sorted(allowed))})"
        )

    return guard
