"""Wire format between the parent and the sandbox child: JSON plus raw array bytes, never pickle.

The parent must not unpickle what the child sends: unpickling runs code, so a child whose sandbox
had been broken could take over the training process through its reply. This format carries only
numbers, strings, numeric arrays and lists, tuples and dicts of them; decoding checks every array's
dtype and size against its bytes, so a malformed message is refused rather than trusted.
"""

from __future__ import annotations

import dataclasses
import json
import math
import struct
import sys
from collections.abc import Callable, Mapping
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

from lgrl.sandbox.namespace import AttrNamespace

#: What the parent gets back: numbers, strings, numeric arrays, and lists/tuples/dicts of them.
Value: TypeAlias = (
    None
    | bool
    | int
    | float
    | str
    | NDArray[Any]
    | list["Value"]
    | tuple["Value", ...]
    | dict[str, "Value"]
)

_DTYPES: dict[str, np.dtype[Any]] = {
    name: np.dtype(name)
    for name in (
        "bool int8 int16 int32 int64 uint8 uint16 uint32 uint64 "
        "float16 float32 float64 complex64 complex128"
    ).split()
}
_MAX_DEPTH = 64
_MAX_NDIM = 32
_LEN = struct.Struct("<Q")


class CodecError(ValueError):
    """A value that cannot be sent, or a message that does not decode; the text says which."""


def encode(value: object, *, keep_tensors: bool = False) -> bytes:
    """``value`` as one message; torch tensors become arrays unless ``keep_tensors``."""
    buffers: list[bytes] = []
    tree = _to_tree(value, buffers, keep_tensors, 0)
    try:
        header = json.dumps({"v": tree, "n": [len(b) for b in buffers]}).encode()
    except (TypeError, ValueError) as err:
        raise CodecError(f"cannot encode the value: {err}") from None
    return _LEN.pack(len(header)) + header + b"".join(buffers)


def decode(
    data: bytes,
    *,
    namespaces: bool = False,
    tensor_factory: Callable[[NDArray[Any]], object] | None = None,
) -> object:
    """The value in ``data``; dicts become :class:`AttrNamespace` when ``namespaces``.

    Arrays sent as tensors are handed to ``tensor_factory`` (the child's ``torch.from_numpy``) when
    one is given, else stay arrays.
    """
    try:
        (size,) = _LEN.unpack_from(data)
        header = json.loads(data[_LEN.size : _LEN.size + size])
        sizes = header["n"]
        if not isinstance(sizes, list) or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in sizes
        ):
            raise CodecError("bad buffer table")
        offsets = [_LEN.size + size]
        for n in sizes:
            offsets.append(offsets[-1] + n)
        if offsets[-1] != len(data):
            raise CodecError("message length does not match its buffer table")
        reader = _Reader(data, offsets, sizes, namespaces, tensor_factory)
        return reader.value(header["v"], "arguments", 0)
    except CodecError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, RecursionError, struct.error) as err:
        raise CodecError(f"malformed message ({type(err).__name__}: {err})") from None


def _to_tree(value: object, buffers: list[bytes], keep_tensors: bool, depth: int) -> object:
    if depth > _MAX_DEPTH:
        raise CodecError(f"value nested more than {_MAX_DEPTH} levels deep")
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.generic):
        if value.dtype.kind in "biuf":
            return value.item()
        value = np.asarray(value)
    if isinstance(value, np.ndarray):
        return {"a": _array(value, buffers)}
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(value, torch.Tensor):
        tensor = value.detach().cpu().resolve_conj().resolve_neg()
        if tensor.dtype == torch.bfloat16:
            tensor = tensor.float()
        return {"T" if keep_tensors else "a": _array(tensor.numpy(), buffers)}
    if isinstance(value, AttrNamespace):
        value = value.as_dict()
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        items: list[object] = []
        for key, item in value.items():
            if not isinstance(key, str):
                raise CodecError(f"dict key {key!r} is not a string")
            items.append([key, _to_tree(item, buffers, keep_tensors, depth + 1)])
        return {"d": items}
    if isinstance(value, list | tuple):
        items = [_to_tree(item, buffers, keep_tensors, depth + 1) for item in value]
        return {"l" if isinstance(value, list) else "t": items}
    raise CodecError(
        f"a value of type {type(value).__name__} cannot be sent (use numbers, numpy arrays, "
        "torch tensors, or lists/tuples/dicts of them)"
    )


def _array(array: NDArray[Any], buffers: list[bytes]) -> list[object]:
    dtype = _DTYPES.get(array.dtype.name)
    if dtype is None:
        raise CodecError(f"arrays of dtype {array.dtype} cannot be sent (use a numeric dtype)")
    native = np.ascontiguousarray(array, dtype=dtype)  # native byte order, C layout
    buffers.append(native.tobytes())
    return [len(buffers) - 1, dtype.name, list(native.shape)]


class _Reader:
    """Rebuilds a value from a decoded header, checking each node (the data may be hostile)."""

    def __init__(
        self,
        data: bytes,
        offsets: list[int],
        sizes: list[int],
        namespaces: bool,
        tensor_factory: Callable[[NDArray[Any]], object] | None,
    ):
        self.data = data
        self.offsets = offsets
        self.sizes = sizes
        self.namespaces = namespaces
        self.tensor_factory = tensor_factory

    def value(self, node: object, path: str, depth: int) -> object:
        if depth > _MAX_DEPTH:
            raise CodecError(f"message nested more than {_MAX_DEPTH} levels deep")
        if node is None or isinstance(node, bool | int | float | str):
            return node
        if not isinstance(node, dict) or len(node) != 1:
            raise CodecError("unknown node")
        ((tag, body),) = node.items()
        if tag in ("l", "t") and isinstance(body, list):
            items = [self.value(item, path, depth + 1) for item in body]
            return items if tag == "l" else tuple(items)
        if tag == "d" and isinstance(body, list):
            fields: dict[str, object] = {}
            for pair in body:
                if not (isinstance(pair, list) and len(pair) == 2 and isinstance(pair[0], str)):
                    raise CodecError("bad dict entry")
                key = pair[0]
                child_path = f"{path}.{key}" if depth else key
                fields[key] = self.value(pair[1], child_path, depth + 1)
            return AttrNamespace(fields, path) if self.namespaces else fields
        if tag in ("a", "T") and isinstance(body, list):
            array = self.array(body)
            if tag == "T" and self.tensor_factory is not None:
                return self.tensor_factory(array)
            return array
        raise CodecError(f"unknown node tag {tag!r}")

    def array(self, body: list[object]) -> NDArray[Any]:
        if len(body) != 3:
            raise CodecError("bad array node")
        index, name, shape = body
        if not isinstance(index, int) or not 0 <= index < len(self.sizes):
            raise CodecError("bad buffer index")
        dtype = _DTYPES.get(name) if isinstance(name, str) else None
        if dtype is None:
            raise CodecError(f"dtype {name!r} is not allowed")
        if not (
            isinstance(shape, list)
            and len(shape) <= _MAX_NDIM
            and all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape)
        ):
            raise CodecError("bad array shape")
        count = math.prod(shape)
        if count * dtype.itemsize != self.sizes[index]:
            raise CodecError("array size does not match its bytes")
        if count == 0:
            return np.zeros(shape, dtype=dtype)
        flat = np.frombuffer(self.data, dtype=dtype, count=count, offset=self.offsets[index])
        return flat.reshape(shape).copy()
