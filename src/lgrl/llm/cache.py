"""Disk cache of LLM calls, so planning is reproducible and re-runs cost nothing.

Each entry is one JSON file named by the sha256 of the canonical request (model, messages,
parameters, prompt version) — never a pickle, so a cache directory is safe to share and to read.
The server URL and the API key are not part of a request: a cached answer is reusable across
servers that serve the same model name, and no secret is ever written.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from datetime import UTC, datetime
from enum import Enum
from pathlib import Path

from lgrl.caches import cache_dir
from lgrl.fileio import OWN_FILE_LIMIT_CHARS, atomic_write_text, read_text_at_most
from lgrl.llm.client import ChatBackend, ChatRequest, Usage
from lgrl.llm.errors import LLMCacheMissError, LLMConfigError

log = logging.getLogger(__name__)

CACHE_FORMAT = 1


class CacheMode(str, Enum):
    """How :class:`CachedChat` uses the cache."""

    USE = "use"  # serve hits, ask the server on a miss and store the answer
    REFRESH = "refresh"  # always ask the server, overwrite the entry
    OFF = "off"  # neither read nor write
    REPLAY = "replay"  # offline: serve hits only, a miss is an error


def default_cache_dir() -> Path:
    """``llm`` under lgrl's cache root (:func:`lgrl.caches.cache_root`: ``$LGRL_CACHE_DIR``,
    else ``~/.cache/lgrl``)."""
    return cache_dir("llm")


def request_key(request: ChatRequest) -> str:
    """sha256 hex digest of the request's canonical JSON."""
    canonical = json.dumps(
        request.to_dict(), sort_keys=True, ensure_ascii=False, separators=(",", ":")
    )
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class DiskCache:
    """Entries at ``directory/<key[:2]>/<key>.json``, each holding the request and the reply."""

    directory: Path

    def path(self, key: str) -> Path:
        return Path(self.directory) / key[:2] / f"{key}.json"

    def get(self, key: str) -> str | None:
        """The cached reply text, or None; an unreadable entry counts as a miss (and is logged)."""
        path = self.path(key)
        try:
            record = json.loads(read_text_at_most(path, OWN_FILE_LIMIT_CHARS))
        except FileNotFoundError:
            return None
        except (OSError, ValueError, RecursionError) as err:  # RecursionError: nested too deeply
            log.warning("ignoring unreadable LLM cache entry %s (%s)", path, err)
            return None
        reply = record.get("response") if isinstance(record, dict) else None
        if not isinstance(reply, str) or record.get("key") != key:
            log.warning("ignoring malformed LLM cache entry %s", path)
            return None
        return reply

    def put(self, key: str, request: ChatRequest, reply: str, usage: Usage | None = None) -> Path:
        """Store ``reply`` with what it cost (``usage``, where the backend reported it)."""
        record: dict[str, object] = {
            "format": CACHE_FORMAT,
            "key": key,
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "request": request.to_dict(),
            "response": reply,
        }
        if usage is not None:
            record["usage"] = usage.to_dict()
        return atomic_write_text(
            self.path(key), json.dumps(record, indent=2, ensure_ascii=False) + "\n"
        )


@dataclass
class CallStats:
    """``calls`` asked of the LLM; ``hits`` of them were served by the cache; the tokens and
    seconds of the answers that were sent, summed over those whose backend reported them."""

    calls: int = 0
    hits: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    seconds: float = 0.0

    @property
    def sent(self) -> int:
        return self.calls - self.hits

    def add_usage(self, usage: Usage) -> None:
        self.prompt_tokens += usage.prompt_tokens or 0
        self.completion_tokens += usage.completion_tokens or 0
        self.seconds += usage.seconds

    def __add__(self, other: CallStats) -> CallStats:
        return CallStats(
            self.calls + other.calls,
            self.hits + other.hits,
            self.prompt_tokens + other.prompt_tokens,
            self.completion_tokens + other.completion_tokens,
            self.seconds + other.seconds,
        )

    def summary(self) -> str:
        """One line, e.g. ``LLM calls: 6 (cache hits: 0, sent: 6); tokens: 5120 in, 640 out;
        41 s``."""
        line = f"LLM calls: {self.calls} (cache hits: {self.hits}, sent: {self.sent})"
        if self.prompt_tokens or self.completion_tokens:
            line += f"; tokens: {self.prompt_tokens} in, {self.completion_tokens} out"
        if self.sent:
            line += f"; {self.seconds:.3g} s waiting for answers"
        return line


@dataclass
class CachedChat:
    """A :class:`ChatBackend` that puts a :class:`DiskCache` in front of another backend.

    ``backend`` may be None only in replay mode (nothing is ever sent).
    """

    backend: ChatBackend | None
    cache: DiskCache | None
    mode: CacheMode = CacheMode.USE
    stats: CallStats = field(default_factory=CallStats)
    #: Whether the latest answer came from the cache (a re-ask loop says so when it gives up).
    last_from_cache: bool = False

    def __post_init__(self) -> None:
        self.mode = CacheMode(self.mode)
        if self.mode is not CacheMode.OFF and self.cache is None:
            raise LLMConfigError(f"cache mode {self.mode.value!r} needs a cache directory")
        if self.backend is None and self.mode is not CacheMode.REPLAY:
            raise LLMConfigError(f"cache mode {self.mode.value!r} needs an LLM server to ask")

    def complete(self, request: ChatRequest) -> str:
        self.stats.calls += 1
        self.last_from_cache = False
        key = request_key(request)
        if self.mode in (CacheMode.USE, CacheMode.REPLAY):
            assert self.cache is not None
            reply = self.cache.get(key)
            if reply is not None:
                self.stats.hits += 1
                self.last_from_cache = True
                return reply
            if self.mode is CacheMode.REPLAY:
                raise LLMCacheMissError(
                    f"replay mode: no cached answer for a {request.prompt_version or 'chat'} request "
                    f"to {request.model} in {self.cache.directory} (key {key[:12]}); run once with a "
                    "server to fill the cache"
                )
        assert self.backend is not None
        try:
            reply = self.backend.complete(request)
        finally:  # an answer cut off at the token limit was paid for too
            usage: Usage | None = getattr(self.backend, "last_usage", None)
            if usage is not None:
                self.stats.add_usage(usage)
        if self.mode is not CacheMode.OFF:
            assert self.cache is not None
            self.cache.put(key, request, reply, usage)
        return reply
