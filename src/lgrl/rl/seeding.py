"""Seeding and RNG state capture, so runs are reproducible and checkpoints resume exactly.

Every state here is made of plain tensors, ints, floats, bools, lists and dicts, so a checkpoint that
holds it loads with ``torch.load(..., weights_only=True)`` (no pickled Python objects).

Agents and the selector do not draw from the global RNGs: each owns ``torch.Generator`` streams
seeded by :func:`derive_seed`, so their draws do not depend on what other code consumed globally.
:func:`capture_rng_state` / :func:`restore_rng_state` cover the global RNGs everything else uses
(envs, data loaders, user code).
"""

from __future__ import annotations

import contextlib
import hashlib
import random
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch


def seed_everything(seed: int, deterministic_torch: bool = False) -> None:
    """Seed Python's, NumPy's and torch's (CPU and all CUDA devices) global RNGs.

    ``deterministic_torch`` also asks torch for deterministic kernels (slower on GPU; some ops then
    raise). Bit-identical CPU runs need nothing more than the seeds.
    """
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if deterministic_torch:
        torch.use_deterministic_algorithms(True)
        torch.backends.cudnn.benchmark = False


#: Reset seeds of the episodes a run is judged on, kept apart from its training episodes' (which
#: reset from the run seed plus the step count): evaluations start at ``EVAL_SEED_BASE + seed``,
#: one fixed episode set per run so that its points compare; videos and the check of an LLM's
#: candidate code policy at ``SHOWCASE_SEED_BASE`` (+ seed).
EVAL_SEED_BASE = 20_000
SHOWCASE_SEED_BASE = 30_000


def derive_seed(seed: int, stream: str) -> int:
    """An independent 63-bit seed for a named stream ("td3/act", "buffer", ...) of a run seed.

    Hashing rather than ``seed + k`` keeps run seed 1's first stream from equalling run seed 0's
    second one.
    """
    digest = hashlib.blake2b(f"{seed}:{stream}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") & (2**63 - 1)


def make_generator(seed: int, device: torch.device | str = "cpu") -> torch.Generator:
    """A ``torch.Generator`` on ``device`` seeded with ``seed``."""
    generator = torch.Generator(device=torch.device(device))
    generator.manual_seed(seed)
    return generator


@contextlib.contextmanager
def seeded_torch(seed: int) -> Iterator[None]:
    """Run a block (e.g. network construction on the CPU) under torch's CPU RNG seeded with ``seed``,
    then put the global CPU RNG back as it was: the block is reproducible and invisible to others."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def generator_state(generator: torch.Generator) -> torch.Tensor:
    """The generator's state as a CPU uint8 tensor (what ``set_generator_state`` takes back)."""
    return generator.get_state().clone()


def set_generator_state(generator: torch.Generator, state: torch.Tensor) -> None:
    """Restore a state from :func:`generator_state`; accepts it on any device (``map_location``)."""
    generator.set_state(state.detach().to("cpu", torch.uint8))


def capture_rng_state() -> dict[str, Any]:
    """Snapshot of the global Python, NumPy, torch CPU and (when present) CUDA RNG states."""
    version, mt_state, gauss_next = random.getstate()
    np_state = np.random.get_state(legacy=True)
    if isinstance(np_state, dict):  # only when the global RandomState is not MT19937
        raise TypeError(f"NumPy's global RNG is {np_state['bit_generator']}, expected MT19937")
    _, keys, pos, has_gauss, cached_gaussian = np_state
    state: dict[str, Any] = {
        "python": {
            "version": int(version),
            "state": torch.tensor(mt_state, dtype=torch.int64),
            "has_gauss": gauss_next is not None,
            "gauss": float(gauss_next or 0.0),
        },
        "numpy": {
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached_gaussian),
        },
        "torch": torch.get_rng_state(),
        "cuda": [],
    }
    if torch.cuda.is_available():
        state["cuda"] = [s.clone() for s in torch.cuda.get_rng_state_all()]
    return state


def restore_rng_state(state: dict[str, Any]) -> None:
    """Restore a snapshot from :func:`capture_rng_state`.

    CUDA states are restored only when this machine has CUDA (a CPU resume of a GPU run keeps going).
    """
    py = state["python"]
    gauss = py["gauss"] if py["has_gauss"] else None
    random.setstate((py["version"], tuple(int(x) for x in py["state"].tolist()), gauss))
    npy = state["numpy"]
    keys = npy["keys"].cpu().numpy().astype(np.uint32)
    np.random.set_state(("MT19937", keys, npy["pos"], npy["has_gauss"], npy["cached_gaussian"]))
    torch.set_rng_state(state["torch"].detach().to("cpu", torch.uint8))
    cuda_states = state.get("cuda", [])
    if cuda_states and torch.cuda.is_available():
        count = min(len(cuda_states), torch.cuda.device_count())
        for index in range(count):
            torch.cuda.set_rng_state(cuda_states[index].detach().to("cpu", torch.uint8), index)
