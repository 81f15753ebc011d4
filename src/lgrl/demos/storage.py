"""Demonstration files: one ``.npz`` of per-transition arrays plus a JSON metadata record.

A demo file feeds an offline buffer for hours of training, so a file that is not what it claims
to be must stop the run at load time, not skew it silently: loading checks the format, two sha256
checksums, the shapes, and (when the caller says what env it has) the task, control mode and
obs/action dims, and fails with one line naming the problem and how to regenerate the file.

The two checksums: ``metadata["sha256"]`` covers the content (every array and the metadata), so
it holds wherever the arrays travel; the zip archive's comment holds the sha256 of all the file's
bytes before it, so a flipped byte anywhere, even in a zip header the reader never looks at, or a
cut-off tail, is caught too.

``.npz`` rather than HDF5: it needs nothing beyond numpy (h5py is only ManiSkill's dependency,
not lgrl's), and ``np.load(allow_pickle=False)`` reads it without running any pickled code.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lgrl.errors import LgrlError
from lgrl.fileio import FileTooLargeError, atomic_write_bytes, read_bytes_at_most

FORMAT = "lgrl-demos"
FORMAT_VERSION = 1
#: The per-transition arrays, in the order the checksum reads them.
ARRAY_NAMES = (
    "obs",
    "action",
    "reward_sparse",
    "reward_dense",
    "next_obs",
    "terminated",
    "truncated",
)
_META_KEY = "meta"
_FILE_DIGEST_LEN = 64  # hex sha256, the archive comment that ends the file
#: The most bytes of a demo file, and of its arrays once decompressed, that are read: a thousand
#: demonstrations of a few hundred steps are tens of megabytes; past this, a file named by
#: mistake (or an archive that inflates without end) is refused before it is loaded.
MAX_DEMO_BYTES = 1_000_000_000
_DTYPES: dict[str, type[np.generic]] = {
    "obs": np.float32,
    "action": np.float32,
    "reward_sparse": np.float32,
    "reward_dense": np.float32,
    "next_obs": np.float32,
    "terminated": np.bool_,
    "truncated": np.bool_,
}


class DemoFileError(LgrlError, ValueError):
    """A demo file that is missing, unreadable, corrupt, or made for another task or env."""


@dataclass
class DemoSet:
    """Successful episodes, concatenated: row t of every array is one transition.

    ``obs``/``next_obs`` are the flat state vectors of ``lgrl.envs.batched.make_env(task, 1)``,
    ``action`` the normalised ``pd_ee_delta_pose`` actions that env was stepped with. Both rewards
    come from the same replay: ``reward_sparse`` is ManiSkill's sparse reward (the success flag),
    ``reward_dense`` its ``normalized_dense`` one, so the sparse and the dense baselines share a
    file. ``metadata`` holds ``episode_lengths`` (episodes are consecutive rows) and ``seeds``.
    """

    obs: NDArray[np.float32]
    action: NDArray[np.float32]
    reward_sparse: NDArray[np.float32]
    reward_dense: NDArray[np.float32]
    next_obs: NDArray[np.float32]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # One dtype per array whoever builds the set, so a generated set equals its loaded copy.
        for name, dtype in _DTYPES.items():
            setattr(self, name, np.asarray(getattr(self, name), dtype=dtype))

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    @property
    def task(self) -> str:
        return str(self.metadata["task"])

    @property
    def obs_dim(self) -> int:
        return int(self.obs.shape[1])

    @property
    def action_dim(self) -> int:
        return int(self.action.shape[1])

    @property
    def episode_lengths(self) -> list[int]:
        return [int(n) for n in self.metadata["episode_lengths"]]

    @property
    def seeds(self) -> list[int]:
        return [int(s) for s in self.metadata["seeds"]]

    def arrays(self) -> dict[str, NDArray[Any]]:
        return {name: getattr(self, name) for name in ARRAY_NAMES}

    def episode_slices(self) -> Iterator[slice]:
        """Row ranges of the episodes, in the order of ``seeds``."""
        start = 0
        for n in self.episode_lengths:
            yield slice(start, start + n)
            start += n


def checksum(arrays: dict[str, NDArray[Any]], metadata: dict[str, Any]) -> str:
    """sha256 over every array (name, dtype, shape, bytes, in :data:`ARRAY_NAMES` order) and the
    metadata without its own ``sha256`` entry, so an edited seed list is caught like a flipped
    observation byte."""
    h = hashlib.sha256()
    for name in ARRAY_NAMES:
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    rest = {k: v for k, v in metadata.items() if k != "sha256"}
    h.update(json.dumps(rest, sort_keys=True).encode())
    return h.hexdigest()


def save_demos(path: str | os.PathLike[str], demos: DemoSet) -> Path:
    """Write ``demos`` atomically (a crash leaves the old file or none, never half of one)."""
    arrays = demos.arrays()
    meta = {**demos.metadata, "format": FORMAT, "format_version": FORMAT_VERSION}
    meta["sha256"] = checksum(arrays, meta)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays, **{_META_KEY: np.array(json.dumps(meta, sort_keys=True))})
    with zipfile.ZipFile(buffer, "a") as archive:  # the comment is the last thing in a zip file
        archive.comment = b"0" * _FILE_DIGEST_LEN
    data = buffer.getvalue()[:-_FILE_DIGEST_LEN]
    demos.metadata = meta
    return atomic_write_bytes(path, data + _file_digest(data))


def _file_digest(data: bytes) -> bytes:
    return hashlib.sha256(data).hexdigest().encode()


def _inflated_size(data: bytes) -> int:
    """The bytes an archive's members take once decompressed, as its directory says (0 for
    what is no zip archive: loading it says what is wrong)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            return sum(member.file_size for member in archive.infolist())
    except (zipfile.BadZipFile, OSError, ValueError):
        return 0


def _regenerate_hint(path: Path, task: str | None) -> str:
    return f"regenerate it with `lgrl demos {task or 'TASK'} --n N --out {path}`"


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def load_demos(
    path: str | os.PathLike[str],
    *,
    task: str | None = None,
    obs_dim: int | None = None,
    action_dim: int | None = None,
    control_mode: str | None = "pd_ee_delta_pose",
) -> DemoSet:
    """Read and verify a demo file; give the env's ``task``/``obs_dim``/``action_dim`` to also
    check that it was made for that env. Raises :class:`DemoFileError` with one line."""
    p = Path(path)
    if not p.is_file():
        raise DemoFileError(
            f"no demo file at {p}; make one with `lgrl demos {task or 'TASK'} --n N --out {p}`"
        )
    try:
        data = read_bytes_at_most(p, MAX_DEMO_BYTES)
    except (FileTooLargeError, OSError) as err:
        raise DemoFileError(
            f"{p} is not a demo file ({_one_line(err)}); " + _regenerate_hint(p, task)
        ) from None
    inflated = _inflated_size(data)
    if inflated > MAX_DEMO_BYTES:
        raise DemoFileError(
            f"{p} is not a demo file (its arrays would take {inflated:,} bytes, more than "
            f"{MAX_DEMO_BYTES:,}); " + _regenerate_hint(p, task)
        )
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            raw = {name: z[name] for name in z.files}
        meta = json.loads(str(raw.pop(_META_KEY)))
        if not isinstance(meta, dict):
            raise ValueError("its metadata is not a JSON object")
    except Exception as err:  # a damaged zip raises anything: BadZipFile, RuntimeError, zlib.error
        raise DemoFileError(
            f"{p} is not a readable demo file (truncated or corrupt: {_one_line(err)}); "
            + _regenerate_hint(p, task)
        ) from err
    hint = _regenerate_hint(p, str(meta.get("task", task or "TASK")))
    if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise DemoFileError(
            f"{p} is not a {FORMAT} file of version {FORMAT_VERSION} (it says "
            f"{meta.get('format')!r} version {meta.get('format_version')!r}); {hint}"
        )
    missing = [name for name in ARRAY_NAMES if name not in raw]
    if missing:
        raise DemoFileError(f"{p} lacks the arrays {', '.join(missing)}; {hint}")
    if checksum(raw, meta) != meta.get("sha256"):
        raise DemoFileError(f"{p} fails its sha256 checksum (corrupt or edited); {hint}")
    cut = len(data) - _FILE_DIGEST_LEN
    if cut < 0 or data[cut:] != _file_digest(data[:cut]):
        raise DemoFileError(
            f"{p} is corrupt (its bytes fail the file checksum in its zip comment); {hint}"
        )
    demos = DemoSet(**{name: raw[name] for name in ARRAY_NAMES}, metadata=meta)
    _check_consistent(p, demos, hint)
    _check_env(p, demos, task, obs_dim, action_dim, control_mode)
    return demos


def within_horizon(demos: DemoSet, max_steps: int, source: str = "the demo file") -> DemoSet:
    """The episodes of ``demos`` that take at most ``max_steps`` control steps.

    A policy that copies a demonstration longer than its episode cannot succeed in time, so RLPD
    learns only from the ones that fit (the issue that set up Fig. 3's baselines). No episode
    fitting is a one-line error naming the length the run would need.
    """
    lengths = demos.episode_lengths
    keep = [n <= max_steps for n in lengths]
    if all(keep):
        return demos
    if not any(keep):
        raise DemoFileError(
            f"none of the {len(lengths)} demos in {source} fits a {max_steps}-step episode "
            f"(they take {min(lengths)}-{max(lengths)} steps); train with --episode-steps "
            f"{max(lengths)} or more"
        )
    ends = np.cumsum(lengths)
    rows = np.concatenate(
        [np.arange(end - n, end) for n, end, k in zip(lengths, ends, keep, strict=True) if k]
    )
    meta = dict(demos.metadata)
    meta["episode_lengths"] = [n for n, k in zip(lengths, keep, strict=True) if k]
    meta["seeds"] = [s for s, k in zip(demos.seeds, keep, strict=True) if k]
    meta["dropped_longer_than"] = max_steps
    meta["source_sha256"] = meta.pop("sha256", None)  # the subset is not the file's content
    arrays = {name: getattr(demos, name)[rows] for name in ARRAY_NAMES}
    return DemoSet(**arrays, metadata=meta)


def _check_consistent(p: Path, demos: DemoSet, hint: str) -> None:
    """Shapes agree with each other and with the metadata (a file can be consistent with its
    checksum and still have been written wrong, e.g. by an older writer)."""
    n = len(demos)
    rows = {name: a.shape[0] for name, a in demos.arrays().items()}
    if any(r != n for r in rows.values()) or demos.obs.ndim != 2 or demos.action.ndim != 2:
        raise DemoFileError(f"{p} has arrays of inconsistent shapes {rows}; {hint}")
    meta = demos.metadata
    if (meta.get("obs_dim"), meta.get("action_dim")) != (demos.obs_dim, demos.action_dim):
        raise DemoFileError(f"{p}: its metadata's dims disagree with its arrays; {hint}")
    if sum(demos.episode_lengths) != n or len(demos.seeds) != len(demos.episode_lengths):
        raise DemoFileError(f"{p}: its episode lengths or seeds disagree with its arrays; {hint}")


def _check_env(
    p: Path,
    demos: DemoSet,
    task: str | None,
    obs_dim: int | None,
    action_dim: int | None,
    control_mode: str | None,
) -> None:
    fix = f"generate {task}'s with `lgrl demos {task} --n N`" if task else _regenerate_hint(p, None)
    if task is not None and demos.task != task:
        raise DemoFileError(f"{p} holds demonstrations of {demos.task!r}, not {task!r}; {fix}")
    file_mode = demos.metadata.get("control_mode")
    if control_mode is not None and file_mode != control_mode:
        raise DemoFileError(
            f"{p} has {file_mode!r} actions, the agents use {control_mode!r}; "
            + _regenerate_hint(p, demos.task)
        )
    want = (obs_dim or demos.obs_dim, action_dim or demos.action_dim)
    if want != (demos.obs_dim, demos.action_dim):
        versions = demos.metadata.get("versions", {})
        raise DemoFileError(
            f"{p} has obs/action dims {demos.obs_dim}/{demos.action_dim}, this env "
            f"{want[0]}/{want[1]} (the file was made with lgrl {versions.get('lgrl')} and "
            f"ManiSkill {versions.get('mani_skill')}); " + _regenerate_hint(p, demos.task)
        )
