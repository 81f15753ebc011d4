"""Errors of the LLM layer; each is a one-line :class:`LgrlError` the CLI prints without a traceback."""

from __future__ import annotations

from lgrl.errors import LgrlError


class LLMError(LgrlError, RuntimeError):
    """Base for anything that went wrong talking to an LLM or its cache."""


class LLMConfigError(LLMError):
    """The client cannot be built, e.g. no API key in the environment."""


class LLMRequestError(LLMError):
    """The server refused a request in a way retrying cannot fix (401, 404, 400...)."""


class LLMRetriesExhaustedError(LLMError):
    """Transient failures (429, 5xx, timeouts, connection errors) outlasted the retry budget."""


class LLMResponseError(LLMError):
    """The server answered, but not with a chat completion (a wrong URL or a broken server)."""


class LLMCacheMissError(LLMError):
    """Replay mode was asked for a request that is not in the cache."""


class LLMTruncatedError(LLMResponseError):
    """The answer was cut off at the server's token limit (``finish_reason: "length"``): the
    text ends mid-answer, so it is re-asked (saying so), never parsed."""

    def __init__(
        self,
        message: str,
        partial: str,
        max_tokens: int | None,
        tokens: tuple[int | None, int | None] = (None, None),
    ):
        super().__init__(message)
        self.partial = partial
        self.max_tokens = max_tokens
        self.tokens = tokens  # (prompt, completion) as reported: a cut-off answer costs them too


class LLMDeadlineError(LLMError):
    """No answer came before the caller's deadline (all attempts and waits included)."""
