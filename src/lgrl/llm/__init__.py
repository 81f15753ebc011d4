"""Talking to LLMs: an OpenAI-compatible chat client with bounded retries, and a disk cache."""

from lgrl.llm.cache import (
    CachedChat,
    CacheMode,
    CallStats,
    DiskCache,
    default_cache_dir,
    request_key,
)
from lgrl.llm.client import (
    API_KEY_ENV_VARS,
    ChatBackend,
    ChatRequest,
    OpenAIChatBackend,
    RetryPolicy,
    api_key_from_env,
)
from lgrl.llm.errors import (
    LLMCacheMissError,
    LLMConfigError,
    LLMDeadlineError,
    LLMError,
    LLMRequestError,
    LLMResponseError,
    LLMRetriesExhaustedError,
)
from lgrl.llm.jsonparse import extract_json

__all__ = [
    "API_KEY_ENV_VARS",
    "CacheMode",
    "CachedChat",
    "CallStats",
    "ChatBackend",
    "ChatRequest",
    "DiskCache",
    "LLMCacheMissError",
    "LLMConfigError",
    "LLMError",
    "LLMRequestError",
    "LLMResponseError",
    "LLMDeadlineError",
    "LLMRetriesExhaustedError",
    "OpenAIChatBackend",
    "RetryPolicy",
    "api_key_from_env",
    "default_cache_dir",
    "extract_json",
    "request_key",
]
