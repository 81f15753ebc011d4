"""The disk cache: keys, JSON entries, atomic writes, and the four modes."""

from __future__ import annotations

import json
import os

import pytest

from lgrl import fileio
from lgrl.llm import (
    CachedChat,
    CacheMode,
    ChatRequest,
    DiskCache,
    LLMCacheMissError,
    LLMConfigError,
    OpenAIChatBackend,
    RetryPolicy,
    request_key,
)
from llm_server import FakeLLMServer

KEY = "sk-cache-secret-abcdef"


def make_request(content: str = "hi", **kw) -> ChatRequest:
    return ChatRequest.build("m", [{"role": "user", "content": content}], **kw)


class CountingBackend:
    def __init__(self) -> None:
        self.calls = 0

    def complete(self, request: ChatRequest) -> str:
        self.calls += 1
        return f"answer {self.calls}"


def test_key_covers_the_whole_request():
    base = make_request(prompt_version="p@1")
    assert request_key(base) == request_key(make_request(prompt_version="p@1"))
    variants = [
        make_request("other", prompt_version="p@1"),
        make_request(prompt_version="p@2"),
        make_request(prompt_version="p@1", temperature=0.5),
        make_request(prompt_version="p@1", max_tokens=10),
        ChatRequest.build("m2", base.message_dicts(), prompt_version="p@1"),
    ]
    keys = {request_key(v) for v in variants}
    assert len(keys) == len(variants) and request_key(base) not in keys
    assert len(request_key(base)) == 64


def test_entries_are_plain_json(tmp_path):
    cache = DiskCache(tmp_path)
    request = make_request()
    key = request_key(request)
    path = cache.put(key, request, "reply text")
    assert path == tmp_path / key[:2] / f"{key}.json"
    record = json.loads(path.read_text())
    assert record["response"] == "reply text" and record["request"] == request.to_dict()
    assert cache.get(key) == "reply text"
    assert cache.get("0" * 64) is None


def test_unreadable_entries_are_misses(tmp_path):
    cache = DiskCache(tmp_path)
    key = request_key(make_request())
    cache.path(key).parent.mkdir(parents=True)
    cache.path(key).write_text("{truncated")
    assert cache.get(key) is None
    cache.path(key).write_text(json.dumps({"key": "other", "response": "x"}))
    assert cache.get(key) is None


def test_writes_are_atomic(tmp_path, monkeypatch):
    target = tmp_path / "entry.json"
    fileio.atomic_write_text(target, "old")

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        fileio.atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["entry.json"]  # no temporary left behind


def test_use_mode_asks_once(tmp_path):
    inner = CountingBackend()
    chat = CachedChat(inner, DiskCache(tmp_path), CacheMode.USE)
    assert chat.complete(make_request()) == "answer 1"
    assert chat.complete(make_request()) == "answer 1"
    assert inner.calls == 1
    assert (chat.stats.calls, chat.stats.hits, chat.stats.sent) == (2, 1, 1)


def test_refresh_mode_asks_again_and_overwrites(tmp_path):
    inner = CountingBackend()
    CachedChat(inner, DiskCache(tmp_path), CacheMode.USE).complete(make_request())
    refreshed = CachedChat(inner, DiskCache(tmp_path), CacheMode.REFRESH)
    assert refreshed.complete(make_request()) == "answer 2"
    assert (
        CachedChat(inner, DiskCache(tmp_path), CacheMode.USE).complete(make_request()) == "answer 2"
    )
    assert inner.calls == 2


def test_off_mode_writes_nothing(tmp_path):
    inner = CountingBackend()
    chat = CachedChat(inner, DiskCache(tmp_path), CacheMode.OFF)
    chat.complete(make_request())
    chat.complete(make_request())
    assert inner.calls == 2 and not any(tmp_path.iterdir())


def test_replay_mode_is_offline(tmp_path):
    CachedChat(CountingBackend(), DiskCache(tmp_path), CacheMode.USE).complete(make_request())
    replay = CachedChat(None, DiskCache(tmp_path), CacheMode.REPLAY)
    assert replay.complete(make_request()) == "answer 1"
    with pytest.raises(LLMCacheMissError, match="replay mode") as info:
        replay.complete(make_request("never asked"))
    assert "\n" not in str(info.value)


def test_modes_that_ask_need_a_backend(tmp_path):
    with pytest.raises(LLMConfigError):
        CachedChat(None, DiskCache(tmp_path), CacheMode.USE)
    with pytest.raises(LLMConfigError):
        CachedChat(CountingBackend(), None, CacheMode.REPLAY)


def test_cache_hit_makes_no_request_and_stores_no_key(tmp_path):
    with FakeLLMServer(["served once"]) as server:
        backend = OpenAIChatBackend(api_key=KEY, base_url=server.base_url, retry=RetryPolicy(0))
        chat = CachedChat(backend, DiskCache(tmp_path), CacheMode.USE)
        assert chat.complete(make_request()) == "served once"
        assert chat.complete(make_request()) == "served once"
    assert server.count == 1
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert len(files) == 1
    assert all(KEY not in p.read_text() for p in files)
