"""The OpenAI-compatible client against a scripted local server: replies, retries, failures, key."""

from __future__ import annotations

import email.utils
import json
import logging
import re
import socket
import threading
import time
from datetime import UTC, datetime, timedelta

import pytest

from lgrl.llm import (
    ChatRequest,
    LLMConfigError,
    LLMRequestError,
    LLMResponseError,
    LLMRetriesExhaustedError,
    OpenAIChatBackend,
    RetryPolicy,
    api_key_from_env,
)
from lgrl.llm.errors import LLMDeadlineError
from lgrl.llm.server import free_port
from llm_server import FakeLLMServer, Reply, completion

KEY = "sk-test-secret-0123456789"
FAST = RetryPolicy(max_retries=2, backoff_s=0.01, max_backoff_s=0.05)
REQUEST = ChatRequest.build("fake-model", [{"role": "user", "content": "hi"}], prompt_version="t@1")


def backend(server: FakeLLMServer, **kw) -> OpenAIChatBackend:
    kw.setdefault("retry", FAST)
    kw.setdefault("timeout_s", 5.0)
    return OpenAIChatBackend(api_key=KEY, base_url=server.base_url, **kw)


def test_valid_reply_and_request_shape():
    with FakeLLMServer(["hello there"]) as server:
        client = backend(server)
        assert client.complete(REQUEST) == "hello there"
    assert server.count == 1 == client.requests
    body = server.requests[0].body
    assert body["model"] == "fake-model"
    assert body["messages"] == [{"role": "user", "content": "hi"}]
    assert body["temperature"] == 0.0
    assert "prompt_version" not in body  # ours, not the server's


def test_429_then_success_is_retried_with_backoff():
    waits: list[float] = []
    with FakeLLMServer([Reply.error(429, "slow down"), "ok"]) as server:
        client = backend(server, sleep=waits.append)
        assert client.complete(REQUEST) == "ok"
    assert server.count == 2 == client.requests
    assert waits == [FAST.delay(0)]


def test_timeout_then_success():
    with FakeLLMServer([Reply(content="late", delay_s=1.0), "on time"]) as server:
        client = backend(server, timeout_s=0.3)
        start = time.monotonic()
        assert client.complete(REQUEST) == "on time"
    assert server.count == 2
    assert time.monotonic() - start < 1.0


def test_timeouts_until_retries_run_out():
    with FakeLLMServer([Reply(content="late", delay_s=1.0)]) as server:
        client = backend(server, timeout_s=0.3, retry=RetryPolicy(1, 0.01, 0.01))
        with pytest.raises(
            LLMRetriesExhaustedError, match=r"2 attempt\(s\).*no answer within 0.3 s"
        ):
            client.complete(REQUEST)
    assert server.count == 2


def test_a_last_attempt_cut_short_by_the_deadline_is_the_deadlines_failure():
    """The deadline shortens the request's timeout; when that ends the last attempt, the error
    is the deadline's (which a caller turns into "ran past its deadline"), not a retry budget's."""
    with FakeLLMServer(["on time", Reply(content="late", delay_s=5.0)]) as server:
        client = backend(server, retry=RetryPolicy(0))
        assert client.complete(REQUEST) == "on time"  # the client's connection is set up
        late = ChatRequest(**{**vars(REQUEST), "deadline": time.monotonic() + 0.5})
        with pytest.raises(LLMDeadlineError, match="in time, last: no answer within 0.5"):
            client.complete(late)
    assert server.count == 2


def test_a_reply_that_trickles_in_is_cut_off_at_the_timeout():
    """A byte a second never trips httpx's per-read timeout; the whole request is bounded."""
    body = json.dumps(completion("late" + " " * 200)).encode()
    listener = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        conn, _ = listener.accept()
        with conn:
            conn.recv(65536)
            head = f"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n"
            conn.sendall(head.encode())
            for byte in body:
                try:
                    conn.sendall(bytes([byte]))
                except OSError:
                    return
                time.sleep(0.2)

    threading.Thread(target=serve, daemon=True).start()
    client = OpenAIChatBackend(
        api_key=KEY,
        base_url=f"http://127.0.0.1:{listener.getsockname()[1]}/v1",
        timeout_s=1.0,
        retry=RetryPolicy(0, 0.01, 0.01),
    )
    start = time.monotonic()
    with pytest.raises(LLMRetriesExhaustedError, match=r"no answer within 1 s"):
        client.complete(REQUEST)
    assert time.monotonic() - start < 5.0
    listener.close()


def test_a_short_key_is_blanked_as_a_token_not_inside_words():
    def echo_key(request):
        return Reply.error(
            401, f"too many tokens; key: any, Bearer {request.headers['Authorization'][7:]}"
        )

    with FakeLLMServer(echo_key) as server:
        client = OpenAIChatBackend(
            api_key="any", base_url=server.base_url, timeout_s=5.0, retry=FAST
        )
        with pytest.raises(LLMRequestError) as info:
            client.complete(REQUEST)
    assert "too many tokens; key: ***, Bearer ***" in str(info.value)


def test_500_until_retries_run_out():
    with FakeLLMServer([Reply.error(500, "boom")]) as server:
        client = backend(server)
        with pytest.raises(LLMRetriesExhaustedError) as info:
            client.complete(REQUEST)
    assert server.count == 3 == client.requests  # 1 + max_retries, no more
    message = str(info.value)
    assert "3 attempt(s)" in message and "HTTP 500" in message and server.base_url in message
    assert "\n" not in message


def test_client_errors_are_not_retried():
    with (
        FakeLLMServer([Reply.error(404, "no such model")]) as server,
        pytest.raises(LLMRequestError, match="HTTP 404"),
    ):
        backend(server).complete(REQUEST)
    assert server.count == 1


@pytest.mark.parametrize(
    "reply",
    [
        Reply(body=b"<html>hello</html>", content_type="text/html"),
        Reply(body=b'{"foo": 1}'),
        Reply(body=b"{not json", content_type="application/json"),
        Reply(body=b'{"choices": [{"message": {"role": "assistant"}}]}'),
    ],
    ids=["html", "no-choices", "broken-json", "no-content"],
)
def test_garbage_answers_fail_at_once_with_a_clear_message(reply):
    with (
        FakeLLMServer([reply]) as server,
        pytest.raises(LLMResponseError, match="instead of a chat completion"),
    ):
        backend(server).complete(REQUEST)
    assert server.count == 1


def test_non_http_garbage_is_a_bounded_connection_failure():
    with (
        FakeLLMServer([Reply(raw=b"\x00\x01garbage\r\n\r\n")]) as server,
        pytest.raises(LLMRetriesExhaustedError, match="connection error"),
    ):
        backend(server).complete(REQUEST)
    assert server.count == 3


def test_connection_refused_is_retried_then_reported():
    port = free_port()  # a port nobody listens on
    client = OpenAIChatBackend(api_key=KEY, base_url=f"http://127.0.0.1:{port}/v1", retry=FAST)
    with pytest.raises(LLMRetriesExhaustedError, match="connection error"):
        client.complete(REQUEST)
    assert client.requests == 3


def test_retry_policy_doubles_up_to_the_cap_and_honours_retry_after():
    policy = RetryPolicy(max_retries=5, backoff_s=0.5, max_backoff_s=3.0)
    assert [policy.delay(i) for i in range(4)] == [0.5, 1.0, 2.0, 3.0]
    assert policy.delay(0, retry_after_s=2.0) == 2.0
    assert policy.delay(0, retry_after_s=60.0) == 3.0


def test_retry_after_header_is_used():
    waits: list[float] = []
    limited = Reply.error(429, headers={"Retry-After": "0.04"})
    with FakeLLMServer([limited, "ok"]) as server:
        assert backend(server, sleep=waits.append).complete(REQUEST) == "ok"
    assert waits == [0.04]


def test_retry_after_as_an_http_date_or_nan():
    """RFC 9110 allows a date; a NaN is no delay at all, and the policy's own backoff is used."""
    waits: list[float] = []
    soon = email.utils.format_datetime(datetime.now(UTC) + timedelta(seconds=3), usegmt=True)
    replies = [
        Reply.error(429, headers={"Retry-After": soon}),
        Reply.error(429, headers={"Retry-After": "nan"}),
        "ok",
    ]
    patient = RetryPolicy(max_retries=2, backoff_s=0.01, max_backoff_s=10.0)
    with FakeLLMServer(replies) as server:
        assert backend(server, sleep=waits.append, retry=patient).complete(REQUEST) == "ok"
    assert 1.0 < waits[0] <= 3.0 and waits[1] == patient.delay(1)


def test_missing_key_names_both_variables(monkeypatch):
    monkeypatch.delenv("LGRL_LLM_API_KEY", raising=False)
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with pytest.raises(LLMConfigError) as info:
        api_key_from_env()
    assert "LGRL_LLM_API_KEY" in str(info.value) and "OPENAI_API_KEY" in str(info.value)


def test_key_precedence(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "second")
    monkeypatch.setenv("LGRL_LLM_API_KEY", "first")
    assert api_key_from_env() == "first"
    monkeypatch.setenv("LGRL_LLM_API_KEY", " ")
    assert api_key_from_env() == "second"


def test_key_never_logged_nor_in_errors(caplog):
    """Even a server that echoes the key back in its error message does not leak it."""

    def echo_key(request):
        return Reply.error(401, f"bad key {request.headers.get('Authorization', '')}")

    caplog.set_level(logging.DEBUG)
    messages = []
    with FakeLLMServer([Reply.error(503), Reply.error(429), "fine"]) as server:
        client = backend(server)
        assert client.complete(REQUEST) == "fine"
        messages.append(repr(client))
    with FakeLLMServer(echo_key) as server:
        with pytest.raises(LLMRequestError) as info:
            backend(server).complete(REQUEST)
        messages.append(str(info.value))
    assert KEY in server.requests[0].headers["Authorization"]  # it was sent...
    assert "***" in messages[-1]
    assert caplog.records  # retries were logged...
    for text in [caplog.text, *messages]:
        assert KEY not in text  # ...but the key was never written


@pytest.mark.parametrize(
    ("url", "words"),
    [
        ("http://[::1", "is not a URL (Invalid IPv6 URL)"),
        ("http://127.0.0.1:99999/v1", "is not a URL (Port out of range"),
        ("", "is not an http(s) URL with a host"),
        ("localhost:8080/v1", "is not an http(s) URL with a host"),
        ("ftp://example.org/v1", "is not an http(s) URL with a host"),
    ],
)
def test_a_server_url_no_request_could_reach_is_refused_before_any_is_sent(url, words):
    with pytest.raises(LLMConfigError, match=re.escape(words)):
        OpenAIChatBackend(api_key=KEY, base_url=url)
