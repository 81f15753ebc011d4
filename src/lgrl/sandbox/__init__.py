"""A sandbox for LLM-written code: Text2Reward's reward functions and ExploRLLM's code policies.

Two layers, then a process boundary. :func:`check_source` parses the code with :mod:`ast` and
refuses anything not on an allow-list (syntax, builtins, module members; no dunder/private names;
imports only of math, numpy and torch) before any process starts. :class:`SandboxedFunction` runs
checked code in a child process that routes every attribute read through a type-aware guard, sees
only proxy modules and a few builtins, and is held to per-call CPU-time, address-space and
wall-clock limits; everything that goes wrong comes back as one :class:`SandboxError`.

Why hand-written: no well-kept library offers an AST allow-list plus an rlimit'ed process for
numeric code. RestrictedPython (not installed here, and not added) is a compiler for Zope's
through-the-web scripts: it rewrites code to call policy hooks the host must supply, is oriented
to denying known-bad names rather than listing allowed ones, and neither limits CPU time or
memory nor isolates a process. PyPy's sandbox and seccomp-based tools are heavier than this needs.
See ``docs/sandbox.md``.
"""

from lgrl.sandbox.codec import Value
from lgrl.sandbox.errors import Reason, SandboxError
from lgrl.sandbox.function import SandboxedFunction
from lgrl.sandbox.limits import SandboxLimits
from lgrl.sandbox.static_check import CheckedCode, check_source

__all__ = [
    "CheckedCode",
    "Reason",
    "SandboxError",
    "SandboxLimits",
    "SandboxedFunction",
    "Value",
    "check_source",
]
