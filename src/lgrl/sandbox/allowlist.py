"""What sandboxed code may use: syntax, builtins, module members and attributes of values.

Everything here is an allow-list: a construct, name or attribute that is not listed is refused,
so a numpy or torch release that adds a function adds nothing to what the code can reach. Only pure
numeric parts are listed: no file, network, pickle, ctypes, operator-registry or global-config
function (``np.load``, ``np.memmap``, ``torch.save``, ``torch.hub``, ``torch.ops`` ... are absent).
"""

from __future__ import annotations

import ast

#: AST node types the code may contain. Left out on purpose: class, async, with, try (a caught
#: exception object is a path to frames, and catching MemoryError would defeat the memory limit),
#: raise, global/nonlocal, yield/await (generator frames), match (class patterns read attributes).
ALLOWED_NODES: frozenset[type[ast.AST]] = frozenset(
    {
        # module and statements
        ast.Module,
        ast.FunctionDef,
        ast.Return,
        ast.Delete,
        ast.Assign,
        ast.AugAssign,
        ast.AnnAssign,
        ast.For,
        ast.While,
        ast.If,
        ast.Expr,
        ast.Pass,
        ast.Break,
        ast.Continue,
        ast.Assert,
        ast.Import,
        ast.ImportFrom,
        ast.alias,
        # function signatures and calls
        ast.arguments,
        ast.arg,
        ast.keyword,
        ast.Lambda,
        ast.Call,
        # expressions
        ast.BoolOp,
        ast.NamedExpr,
        ast.BinOp,
        ast.UnaryOp,
        ast.IfExp,
        ast.Compare,
        ast.Constant,
        ast.Name,
        ast.Attribute,
        ast.Subscript,
        ast.Slice,
        ast.Starred,
        ast.List,
        ast.Tuple,
        ast.Dict,
        ast.Set,
        ast.ListComp,
        ast.SetComp,
        ast.DictComp,
        ast.GeneratorExp,
        ast.comprehension,
        ast.JoinedStr,
        ast.FormattedValue,
        # contexts and operators
        ast.Load,
        ast.Store,
        ast.Del,
        ast.And,
        ast.Or,
        ast.Add,
        ast.Sub,
        ast.Mult,
        ast.MatMult,
        ast.Div,
        ast.FloorDiv,
        ast.Mod,
        ast.Pow,
        ast.LShift,
        ast.RShift,
        ast.BitOr,
        ast.BitXor,
        ast.BitAnd,
        ast.UAdd,
        ast.USub,
        ast.Not,
        ast.Invert,
        ast.Eq,
        ast.NotEq,
        ast.Lt,
        ast.LtE,
        ast.Gt,
        ast.GtE,
        ast.Is,
        ast.IsNot,
        ast.In,
        ast.NotIn,
    }
)

#: How a refusal names a construct that is not allowed (anything else: by its AST node name).
REFUSED_NODE_NAMES: dict[type[ast.AST], str] = {
    ast.ClassDef: "class definitions are not allowed (use functions and dicts)",
    ast.AsyncFunctionDef: "async functions are not allowed",
    ast.AsyncFor: "async for is not allowed",
    ast.AsyncWith: "async with is not allowed",
    ast.Await: "await is not allowed",
    ast.With: "with statements are not allowed",
    ast.Try: "try/except is not allowed (let errors propagate; the sandbox reports them)",
    ast.TryStar: "try/except* is not allowed",
    ast.Raise: "raise is not allowed (return a value instead)",
    ast.Global: "global statements are not allowed (return values instead)",
    ast.Nonlocal: "nonlocal statements are not allowed (return values instead)",
    ast.Yield: "yield (generators) is not allowed (return a list or an array)",
    ast.YieldFrom: "yield from (generators) is not allowed",
    ast.Match: "match statements are not allowed (use if/elif)",
}

#: Builtins the code may call, each harmless on any argument. Absent on purpose: eval, exec,
#: compile, open, __import__, getattr/setattr/delattr/hasattr, globals, locals, vars, dir, type,
#: object, id, input, print, breakpoint, help, memoryview, iter/next, exceptions.
ALLOWED_BUILTINS: frozenset[str] = frozenset(
    {
        "abs",
        "all",
        "any",
        "bool",
        "dict",
        "divmod",
        "enumerate",
        "filter",
        "float",
        "int",
        "isinstance",
        "len",
        "list",
        "map",
        "max",
        "min",
        "pow",
        "range",
        "reversed",
        "round",
        "set",
        "sorted",
        "sum",
        "tuple",
        "zip",
    }
)

#: Modules the code may import (dotted submodules included) and, per module, the members it may use.
#: A submodule is reachable only if it is also a member of its parent (``numpy`` lists ``linalg``).
MODULE_MEMBERS: dict[str, frozenset[str]] = {
    "math": frozenset(
        """
        pi e tau inf nan
        sqrt exp expm1 log log2 log10 log1p pow fabs copysign hypot dist fsum prod
        sin cos tan asin acos atan atan2 sinh cosh tanh asinh acosh atanh degrees radians
        floor ceil trunc fmod isfinite isinf isnan isclose erf erfc
        """.split()
    ),
    "numpy": frozenset(
        """
        pi e inf nan newaxis
        bool_ int8 int16 int32 int64 uint8 float16 float32 float64 complex64 complex128 ndarray
        abs absolute sqrt cbrt square exp exp2 expm1 log log2 log10 log1p
        sin cos tan arcsin arccos arctan arctan2 sinh cosh tanh arcsinh arccosh arctanh
        hypot deg2rad rad2deg degrees radians floor ceil trunc rint round around fix sign
        clip maximum minimum fmax fmin power float_power add subtract multiply divide true_divide
        floor_divide mod remainder fmod negative positive reciprocal heaviside
        isnan isinf isfinite isclose allclose array_equal nan_to_num
        logical_and logical_or logical_not logical_xor
        greater greater_equal less less_equal equal not_equal where select interp
        sum mean median std var min max amin amax prod cumsum cumprod argmin argmax any all
        average nansum nanmean nanmin nanmax nanstd ptp count_nonzero
        dot vdot matmul inner outer cross einsum tensordot trace diag diagonal linalg
        stack vstack hstack dstack column_stack concatenate reshape transpose expand_dims squeeze
        broadcast_to broadcast_arrays tile repeat swapaxes moveaxis ravel
        atleast_1d atleast_2d atleast_3d split array_split flip roll take_along_axis
        sort argsort unique searchsorted meshgrid
        zeros ones full empty zeros_like ones_like full_like empty_like
        arange linspace logspace eye identity array asarray copy shape ndim size
        """.split()
    ),
    "numpy.linalg": frozenset("norm det inv pinv solve eigh svd".split()),
    "torch": frozenset(
        """
        pi e inf nan
        bool uint8 int8 int16 int32 int64 int long float16 half bfloat16 float32 float
        float64 double complex64 Tensor is_tensor
        tensor as_tensor from_numpy zeros ones full empty zeros_like ones_like full_like empty_like
        arange linspace logspace eye
        stack cat concat concatenate hstack vstack where clamp clip clamp_min clamp_max
        abs absolute sqrt rsqrt square exp exp2 expm1 log log2 log10 log1p
        sin cos tan asin acos atan atan2 arcsin arccos arctan arctan2 sinh cosh tanh
        asinh acosh atanh sigmoid softmax sign floor ceil trunc round frac deg2rad rad2deg hypot
        maximum minimum fmax fmin max min amax amin sum mean median std var prod cumsum cumprod
        argmin argmax any all norm dist cdist dot matmul mm bmm einsum cross outer inner
        isnan isinf isfinite isclose allclose equal nan_to_num
        logical_and logical_or logical_not logical_xor eq ne lt le gt ge greater less
        pow add sub subtract mul multiply div divide neg negative reciprocal remainder fmod
        reshape flatten squeeze unsqueeze transpose permute broadcast_to broadcast_tensors
        gather index_select sort argsort topk unique flip roll diag diagonal trace tril triu
        heaviside numel linalg nn
        """.split()
    ),
    "torch.linalg": frozenset(
        "norm vector_norm matrix_norm det inv pinv solve cross eigh svd".split()
    ),
    "torch.nn": frozenset({"functional"}),
    "torch.nn.functional": frozenset(
        """
        relu softplus sigmoid tanh softmax log_softmax normalize cosine_similarity
        pairwise_distance mse_loss l1_loss smooth_l1_loss huber_loss
        """.split()
    ),
}

#: The modules a program may import, as its author would write them.
TOP_LEVEL_MODULES: tuple[str, ...] = ("math", "numpy", "torch")

#: Names that mean a module by convention; using one without importing it is refused with the fix.
CONVENTIONAL_ALIASES: dict[str, str] = {
    "np": "import numpy as np",
    "numpy": "import numpy",
    "torch": "import torch",
    "math": "import math",
}

# Attributes of values, checked at run time against the value's type (the static check cannot know
# types, so it only refuses dunder/private names there). Data fields of a state are always allowed.
ARRAY_ATTRS: frozenset[str] = frozenset(
    """
    shape ndim size dtype T real imag
    sum mean std var min max argmin argmax prod cumsum cumprod any all clip round
    reshape flatten ravel squeeze transpose swapaxes astype copy item tolist dot nonzero
    sort argsort repeat trace diagonal conj fill
    """.split()
)
TENSOR_ATTRS: frozenset[str] = frozenset(
    """
    shape ndim dtype device T mT real imag
    sum mean std var min max amin amax argmin argmax prod cumsum any all
    abs sqrt square exp log log1p sin cos tan tanh sigmoid sign floor ceil round clamp clip
    norm pow neg reciprocal maximum minimum isnan isinf isfinite nan_to_num
    logical_and logical_or logical_not eq ne lt le gt ge
    reshape view view_as flatten squeeze unsqueeze transpose permute expand expand_as repeat
    unbind chunk split contiguous float double half int long bool to type_as
    clone detach cpu numpy item tolist size dim numel dot matmul where masked_fill gather
    new_zeros new_ones new_full new_tensor
    """.split()
)
#: torch's (values, indices) results of max/min/sort/topk along a dimension.
TORCH_RETURN_TYPE_ATTRS: frozenset[str] = frozenset({"values", "indices"})
LIST_ATTRS: frozenset[str] = frozenset(
    "append extend insert pop remove index count copy reverse sort clear".split()
)
TUPLE_ATTRS: frozenset[str] = frozenset({"index", "count"})
DICT_ATTRS: frozenset[str] = frozenset("keys values items get copy update pop setdefault".split())
SET_ATTRS: frozenset[str] = frozenset(
    "add discard remove pop copy update union intersection difference".split()
)
NUMBER_ATTRS: frozenset[str] = frozenset({"real", "imag", "is_integer", "conjugate"})
#: No ``format``/``format_map``: their field syntax (``"{0.__class__}"``) reads attributes.
STR_ATTRS: frozenset[str] = frozenset(
    "startswith endswith lower upper strip split join replace".split()
)
