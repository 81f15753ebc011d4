"""Chat completions from any OpenAI-compatible server (OpenAI, vLLM, Ollama, llama.cpp) via ``openai``.

The SDK's own retries are switched off (``max_retries=0``) and done here instead, so that every
attempt is counted, the budget is explicit and each retry is logged. Transient failures (429, 408,
409, 5xx, timeouts, connection errors) are retried with capped exponential backoff; anything else
fails at once with a message naming the server. The API key lives only inside the SDK client: it is
not part of a request, so it can reach neither the cache nor a log line, and error texts are scrubbed
of it in case a server echoes it back.
"""

from __future__ import annotations

import email.utils
import logging
import math
import os
import re
import threading
import time
import urllib.parse
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, Protocol, TypeVar, cast

import httpx
import openai
from openai.types.chat import (
    ChatCompletionAssistantMessageParam,
    ChatCompletionDeveloperMessageParam,
    ChatCompletionMessageParam,
    ChatCompletionSystemMessageParam,
    ChatCompletionUserMessageParam,
)

from lgrl.llm.errors import (
    LLMConfigError,
    LLMDeadlineError,
    LLMRequestError,
    LLMResponseError,
    LLMRetriesExhaustedError,
    LLMTruncatedError,
)
from lgrl.llm.structured import (
    FORMS,
    ResponseSchema,
    is_format_refusal,
    next_form,
    request_params,
)

log = logging.getLogger(__name__)
_T = TypeVar("_T")

#: Environment variables read for the API key, first match wins.
API_KEY_ENV_VARS: tuple[str, ...] = ("LGRL_LLM_API_KEY", "OPENAI_API_KEY")
_TRANSIENT_STATUS = frozenset({408, 409, 429})
#: Time left before a deadline below which no request is worth sending (nor retrying).
_TOO_LATE_S = 0.05
#: The most bytes of a server's reply that are read: an answer (a plan, a reward function, a
#: code policy) is a few kilobytes; a bigger reply is refused before it is parsed (a 50 MB one
#: took a gigabyte to parse). Replies are asked for uncompressed, so bytes read are bytes parsed.
MAX_REPLY_BYTES = 4_000_000


class _ReplyTooLarge(Exception):
    """A reply past :data:`MAX_REPLY_BYTES` (raised inside the HTTP client, found by
    :meth:`OpenAIChatBackend._create` as the cause of the SDK's connection error)."""

    def __init__(
        self,
        what: str,
        fix: str = "lower the request's max_tokens, or use a server that keeps to it",
    ) -> None:
        super().__init__(what)
        self.what, self.fix = what, fix


class _BoundedBody(httpx.SyncByteStream):
    """A response body that raises :class:`_ReplyTooLarge` past ``limit`` bytes, as they come."""

    def __init__(self, inner: httpx.SyncByteStream, limit: int) -> None:
        self._inner, self._limit = inner, limit

    def __iter__(self) -> Iterator[bytes]:
        seen = 0
        for chunk in self._inner:
            seen += len(chunk)
            if seen > self._limit:
                raise _ReplyTooLarge(f"a reply of more than {self._limit:,} bytes")
            yield chunk

    def close(self) -> None:
        self._inner.close()


def _bound_reply(response: httpx.Response) -> None:
    """httpx's response hook (run before the body is read): refuse a reply whose declared
    length or encoding is past what is read, and read the rest no further than the limit."""
    length = response.headers.get("content-length", "")
    if length.isdigit() and int(length) > MAX_REPLY_BYTES:
        raise _ReplyTooLarge(f"a reply of {int(length):,} bytes (at most {MAX_REPLY_BYTES:,})")
    encoding = response.headers.get("content-encoding", "identity").strip().lower()
    if encoding not in ("", "identity"):  # its size once decoded is not bounded by its bytes
        raise _ReplyTooLarge(
            f"a {encoding}-compressed reply, though asked for none",
            "use a server (or proxy) that answers uncompressed when asked to",
        )
    if isinstance(response.stream, httpx.SyncByteStream):
        response.stream = _BoundedBody(response.stream, MAX_REPLY_BYTES)


@dataclass(frozen=True)
class ChatRequest:
    """Everything that determines an answer; its canonical dict is the cache key's input."""

    model: str
    messages: tuple[tuple[str, str], ...]
    temperature: float = 0.0
    max_tokens: int | None = None
    #: Identifies the prompt template (name and content hash) that produced ``messages``.
    prompt_version: str = ""
    #: The answer's JSON schema, sent as structured output where the server takes it
    #: (:mod:`lgrl.llm.structured`); None: the prompt alone asks for the format.
    response_schema: ResponseSchema | None = None
    #: ``time.monotonic()`` by which the answer must have come (all attempts and waits between
    #: them); None: only the per-request timeout and the retry budget bound it. Not part of
    #: what determines the answer, so not of the cache key.
    deadline: float | None = None

    @classmethod
    def build(cls, model: str, messages: Sequence[dict[str, str]], **params: Any) -> ChatRequest:
        return cls(model, tuple((m["role"], m["content"]) for m in messages), **params)

    def message_dicts(self) -> list[dict[str, str]]:
        return [{"role": role, "content": content} for role, content in self.messages]

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "model": self.model,
            "messages": self.message_dicts(),
            "temperature": self.temperature,
            "max_tokens": self.max_tokens,
            "prompt_version": self.prompt_version,
        }
        if self.response_schema is not None:  # absent otherwise: earlier cache keys stay valid
            out["response_schema"] = {
                "name": self.response_schema.name,
                "schema": self.response_schema.schema,
            }
        return out


class ChatBackend(Protocol):
    """Anything that turns a request into the assistant's reply text."""

    def complete(self, request: ChatRequest) -> str: ...


@dataclass(frozen=True)
class Usage:
    """What one answer cost, as the server reported it (tokens) and as measured (seconds)."""

    prompt_tokens: int | None
    completion_tokens: int | None
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "prompt_tokens": self.prompt_tokens,
            "completion_tokens": self.completion_tokens,
            "seconds": round(self.seconds, 3),
        }


@dataclass(frozen=True)
class RetryPolicy:
    """Bounded retries: ``max_retries`` after the first attempt, delays doubling up to a cap."""

    max_retries: int = 3
    backoff_s: float = 0.5
    max_backoff_s: float = 8.0

    def delay(self, retry_index: int, retry_after_s: float | None = None) -> float:
        """Seconds to wait before retry ``retry_index`` (0-based); honours Retry-After up to the cap."""
        wait = self.backoff_s * (2.0**retry_index)
        if retry_after_s is not None:
            wait = max(wait, retry_after_s)
        return min(wait, self.max_backoff_s)


def api_key_from_env(names: Sequence[str] = API_KEY_ENV_VARS) -> str:
    """The first non-empty variable of ``names``; a one-line error naming them all otherwise."""
    for name in names:
        value = os.environ.get(name, "").strip()
        if value:
            return value
    raise LLMConfigError(
        f"no API key: set {' or '.join(names)} (a local server accepts any non-empty value)"
    )


@dataclass
class _Transient(Exception):
    reason: str
    retry_after_s: float | None = None


@dataclass
class _FormRefused(Exception):
    """The server refused the request's structured-output form (the next one may do)."""

    reason: str


@dataclass
class OpenAIChatBackend:
    """A :class:`ChatBackend` talking to one server; ``requests`` counts HTTP attempts made, and
    ``structured_form`` is the structured-output form (:data:`lgrl.llm.structured.FORMS`) the
    server took, once a request with a schema has been answered."""

    api_key: str = field(repr=False)
    base_url: str | None = None
    timeout_s: float = 120.0
    retry: RetryPolicy = field(default_factory=RetryPolicy)
    sleep: Callable[[float], None] = field(default=time.sleep, repr=False)
    requests: int = field(default=0, init=False)
    structured_form: str | None = field(default=None, init=False)
    #: The usage of the last answer (None before one, or when the server reports none).
    last_usage: Usage | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if not self.api_key:
            raise LLMConfigError(f"empty API key; set {' or '.join(API_KEY_ENV_VARS)}")
        if self.base_url is not None:
            check_base_url(self.base_url)
        http_client = openai.DefaultHttpxClient(
            headers={"Accept-Encoding": "identity"}, event_hooks={"response": [_bound_reply]}
        )
        self._client = openai.OpenAI(
            api_key=self.api_key,
            base_url=self.base_url,
            timeout=self.timeout_s,
            max_retries=0,
            http_client=http_client,
        )
        self.server = str(self._client.base_url).rstrip("/")

    def complete(self, request: ChatRequest) -> str:
        started = time.monotonic()
        self.last_usage = None
        try:
            reply, usage = self._complete(request)
        except LLMTruncatedError as cut:
            self.last_usage = Usage(*cut.tokens, seconds=time.monotonic() - started)
            raise
        self.last_usage = Usage(*usage, seconds=time.monotonic() - started)
        return reply

    def _complete(self, request: ChatRequest) -> tuple[str, tuple[int | None, int | None]]:
        attempts = self.retry.max_retries + 1
        last: _Transient | None = None
        for attempt in range(attempts):
            self._time_left(request, last)
            self.requests += 1
            try:
                return self._attempt(request)
            except _Transient as failure:
                last = failure
                if attempt + 1 == attempts:
                    break
                left = self._time_left(request, last)  # no retry once the deadline has passed
                wait = self.retry.delay(attempt, failure.retry_after_s)
                wait = wait if left is None else min(wait, left)
                log.warning(
                    "LLM request to %s failed (%s); retry %d/%d in %.2g s",
                    self.server,
                    failure.reason,
                    attempt + 1,
                    self.retry.max_retries,
                    wait,
                )
                self.sleep(wait)
        assert last is not None
        self._time_left(request, last)  # a last attempt cut short by the deadline: the deadline's
        raise LLMRetriesExhaustedError(
            f"LLM server {self.server} failed {attempts} attempt(s) in a row, last: {last.reason}"
        )

    def _time_left(self, request: ChatRequest, last: _Transient | None) -> float | None:
        """Seconds to the request's deadline (None: none); raises once it has passed."""
        if request.deadline is None:
            return None
        left = request.deadline - time.monotonic()
        if left <= _TOO_LATE_S:
            why = f", last: {last.reason}" if last else ""
            raise LLMDeadlineError(f"no answer from LLM server {self.server} in time{why}")
        return left

    def _attempt(self, request: ChatRequest) -> tuple[str, tuple[int | None, int | None]]:
        """One request (with a schema, one per structured-output form the server refuses, at
        most one of each); raises :class:`_Transient` for failures worth retrying."""
        schema = request.response_schema
        if schema is None:
            return self._reply_text(request, self._create(request, {}))
        form: str | None = self.structured_form or FORMS[0]
        while form is not None:
            try:
                response = self._create(request, request_params(form, schema))
            except _FormRefused as refusal:
                following = next_form(form)
                log.info(
                    "LLM server %s does not take structured output as %s (%s); trying %s",
                    self.server,
                    form,
                    refusal.reason,
                    following,
                )
                form = following
                self.requests += 1
                continue
            self.structured_form = form
            return self._reply_text(request, response)
        raise AssertionError("the prompt-only form sends no schema, so it is never refused")

    def _create(self, request: ChatRequest, extra: dict[str, Any]) -> object:
        """One HTTP request with ``extra`` keyword arguments (a structured-output form)."""
        params: dict[str, Any] = {"temperature": request.temperature, **extra}
        if request.max_tokens is not None:
            params["max_tokens"] = request.max_tokens
        timeout = self.timeout_s
        if request.deadline is not None:
            timeout = max(0.001, min(timeout, request.deadline - time.monotonic()))
            params["timeout"] = timeout
        try:
            return within_seconds(
                timeout,
                lambda: self._client.chat.completions.create(
                    model=request.model, messages=self._message_params(request), **params
                ),
            )
        except (openai.APITimeoutError, TimeoutError):
            raise _Transient(f"no answer within {timeout:.3g} s") from None
        except openai.APIConnectionError as err:
            if isinstance(err.__cause__, _ReplyTooLarge):  # the same again if asked again
                too_large = err.__cause__
                raise LLMResponseError(
                    f"LLM server {self.server} sent {too_large.what}, which is refused unread: "
                    f"{too_large.fix}"
                ) from None
            raise _Transient(f"connection error: {self._scrub(_root_cause(err))}") from None
        except openai.APIStatusError as err:
            reason = f"HTTP {err.status_code}: {self._scrub(_one_line(err.message))}"
            if extra and is_format_refusal(err.status_code, err.message):
                raise _FormRefused(reason) from None
            if err.status_code in _TRANSIENT_STATUS or err.status_code >= 500:
                raise _Transient(reason, _retry_after(err)) from None
            raise LLMRequestError(
                f"LLM server {self.server} refused the request ({reason})"
            ) from None
        except (openai.APIResponseValidationError, ValueError) as err:
            raise self._not_a_completion(f"unreadable response ({_one_line(str(err))})") from None

    def _message_params(self, request: ChatRequest) -> list[ChatCompletionMessageParam]:
        """The request's messages as the SDK's typed dicts (the same {"role", "content"} dicts)."""
        params: list[ChatCompletionMessageParam] = []
        for role, content in request.messages:
            if role == "system":
                params.append(ChatCompletionSystemMessageParam(role="system", content=content))
            elif role == "user":
                params.append(ChatCompletionUserMessageParam(role="user", content=content))
            elif role == "assistant":
                params.append(
                    ChatCompletionAssistantMessageParam(role="assistant", content=content)
                )
            elif role == "developer":
                params.append(
                    ChatCompletionDeveloperMessageParam(role="developer", content=content)
                )
            else:
                raise LLMRequestError(
                    f"cannot send a message with role {role!r} to LLM server {self.server}; "
                    "use system, user, assistant or developer"
                )
        return params

    def _reply_text(
        self, request: ChatRequest, response: object
    ) -> tuple[str, tuple[int | None, int | None]]:
        """The answer's text and its (prompt, completion) token counts where reported."""
        if isinstance(response, str):
            raise self._not_a_completion(f"a non-JSON body: {_one_line(response)[:80]!r}")
        choices = getattr(response, "choices", None)
        if not isinstance(choices, list) or not choices:
            raise self._not_a_completion("JSON without 'choices'")
        content = getattr(getattr(choices[0], "message", None), "content", None)
        if not isinstance(content, str):
            raise self._not_a_completion("a choice without message text")
        usage = getattr(response, "usage", None)
        tokens = (
            _count(getattr(usage, "prompt_tokens", None)),
            _count(getattr(usage, "completion_tokens", None)),
        )
        if getattr(choices[0], "finish_reason", None) == "length":
            limit = f" of {request.max_tokens}" if request.max_tokens else ""
            raise LLMTruncatedError(
                f"the answer of LLM server {self.server} was cut off at its token limit{limit}",
                content,
                request.max_tokens,
                tokens,
            )
        return content, tokens

    def _not_a_completion(self, what: str) -> LLMResponseError:
        return LLMResponseError(
            f"LLM server {self.server} answered {self._scrub(what)} instead of a chat completion; "
            "is the base URL an OpenAI-compatible endpoint (usually ending in /v1)?"
        )

    def _scrub(self, text: str) -> str:
        """The key blanked out where it stands as a token of its own (echoed in a header or URL);
        inside a word it is no leak, and blanking it there garbles the message ("m***" for
        "many" with the key "any")."""
        if not self.api_key:
            return text
        return re.sub(rf"(?<![\w-]){re.escape(self.api_key)}(?![\w-])", "***", text)


def check_base_url(url: str) -> None:
    """Refuse a server URL no request could reach (no http(s) scheme, no host, a bad port)
    before any is sent: the SDK would raise a traceback, or retry it as a connection failure."""
    example = "give one like http://127.0.0.1:8080/v1 (--base-url or $LGRL_LLM_BASE_URL)"
    try:
        parts = urllib.parse.urlsplit(url)
        parts.port  # noqa: B018  (raises ValueError for a port that is not a number in range)
    except ValueError as err:
        raise LLMConfigError(f"server URL {url!r} is not a URL ({err}); {example}") from None
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise LLMConfigError(f"server URL {url!r} is not an http(s) URL with a host; {example}")


def within_seconds(seconds: float, call: Callable[[], _T]) -> _T:
    """``call()``, or :class:`TimeoutError` once ``seconds`` of wall time have passed.

    httpx's timeouts bound each socket operation, not a request: a server that sends a byte
    every second never trips them, and a reply could take hours. So the request runs in a daemon
    thread that is abandoned at the limit (its socket closes when the process ends or the server
    finishes); httpx offers no whole-request limit to use instead.
    """
    outcome: list[tuple[bool, Any]] = []

    def run() -> None:
        try:
            outcome.append((True, call()))
        except BaseException as err:  # handed to the caller's thread as it is
            outcome.append((False, err))

    thread = threading.Thread(target=run, name="lgrl-llm-request", daemon=True)
    thread.start()
    thread.join(seconds)
    if not outcome:
        raise TimeoutError(f"no answer within {seconds:.3g} s")
    ok, value = outcome[0]
    if ok:
        return cast(_T, value)
    raise value


def _count(value: object) -> int | None:
    return value if isinstance(value, int) else None


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _root_cause(err: BaseException) -> str:
    """The innermost cause's text: 'Connection refused' says more than 'Connection error.'."""
    while err.__cause__ is not None:
        err = err.__cause__
    return _one_line(f"{type(err).__name__}: {err}")


def _retry_after(err: openai.APIStatusError) -> float | None:
    """The server's Retry-After in seconds: a number, or an HTTP date (RFC 9110 allows both)."""
    header = err.response.headers.get("retry-after", "")
    try:
        seconds = float(header)
    except (TypeError, ValueError):
        try:
            when = email.utils.parsedate_to_datetime(header)
        except (TypeError, ValueError):
            return None
        if when.tzinfo is None:  # an HTTP date is in GMT
            when = when.replace(tzinfo=UTC)
        seconds = (when - datetime.now(UTC)).total_seconds()
    return max(0.0, seconds) if math.isfinite(seconds) else None
