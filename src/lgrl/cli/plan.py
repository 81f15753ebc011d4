"""``lgrl plan``: show a task's stored plan, or make a new one with an LLM.

``--llm replay`` (the default) reads the shipped plan (or ``--plan FILE``) and makes no LLM call.
``--llm openai`` runs the three planners against any OpenAI-compatible server, with the disk cache
in front (``--cache``/``--refresh``); ``--cache replay`` re-runs them offline from the cache alone.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from lgrl.errors import InvalidOptionError

if TYPE_CHECKING:  # the LLM client (openai) and torch load only when a plan is made
    from lgrl.llm import CachedChat, CallStats
    from lgrl.planning.schemas import Plan

DEFAULT_MODEL = "gpt-4o"
#: The values of :class:`lgrl.llm.CacheMode` (spelt out so that ``--help`` imports no client).
CACHE_MODES = ("use", "refresh", "off", "replay")
#: The variables :func:`lgrl.llm.api_key_from_env` reads, in order.
API_KEY_ENV_VARS = ("LGRL_LLM_API_KEY", "OPENAI_API_KEY")


def register(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
    common: argparse.ArgumentParser,
) -> None:
    p = subparsers.add_parser(
        "plan",
        parents=[common],
        help="show a task's plan, or make one with an LLM",
        description=(
            "Show the stored plan of a task (--llm replay, no LLM call), or plan it with the three "
            "LLM planners on an OpenAI-compatible server (--llm openai), cached on disk."
        ),
    )
    p.add_argument("task", help="task id, e.g. PegInsertionSide-v1 (see `lgrl tasks`)")
    p.add_argument("--instruction", help="instruction for the planners (default: the task's own)")
    p.add_argument(
        "--llm",
        choices=("replay", "openai"),
        default="replay",
        help="replay: the stored plan, no LLM call (default); openai: plan with an OpenAI-compatible server",
    )
    p.add_argument(
        "--base-url",
        default=os.environ.get("LGRL_LLM_BASE_URL"),
        help="server URL, e.g. http://localhost:11434/v1 (default: $LGRL_LLM_BASE_URL, else OpenAI)",
    )
    p.add_argument(
        "--model",
        default=os.environ.get("LGRL_LLM_MODEL", DEFAULT_MODEL),
        help=f"model name (default: $LGRL_LLM_MODEL, else {DEFAULT_MODEL})",
    )
    p.add_argument(
        "--cache",
        choices=CACHE_MODES,
        default="use",
        help="use: serve cached answers (default); refresh: ask again; off; replay: offline, cache only",
    )
    p.add_argument("--refresh", action="store_true", help="same as --cache refresh")
    p.add_argument(
        "--cache-dir",
        type=Path,
        help="cache folder (default: $LGRL_CACHE_DIR or ~/.cache/lgrl/llm)",
    )
    p.add_argument(
        "--timeout", type=float, default=120.0, help="seconds per LLM request (default 120)"
    )
    p.add_argument(
        "--max-retries", type=int, default=3, help="retries of a failed request (default 3)"
    )
    p.add_argument(
        "--plan", type=Path, metavar="FILE", help="with --llm replay: read this plan file"
    )
    p.add_argument("--out", type=Path, metavar="FILE", help="also write the plan JSON to FILE")
    p.add_argument("--json", action="store_true", help="print the plan as JSON")
    p.epilog = f"The API key is read from {' or '.join(API_KEY_ENV_VARS)}."
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lgrl.llm import CallStats
    from lgrl.planning.planners import LLMPlanner
    from lgrl.planning.store import load_plan, scene_for_task

    scene = scene_for_task(args.task)
    if args.llm == "replay":
        if args.instruction:
            raise InvalidOptionError(
                "--instruction needs --llm openai; a stored plan keeps its own"
            )
        plan = load_plan(args.plan or args.task, scene=scene, expected_task=args.task)
        stats = CallStats()
    else:
        if args.plan:
            raise InvalidOptionError("--plan needs --llm replay")
        chat = build_chat(args)
        plan = LLMPlanner(chat, model=args.model).plan(scene, args.instruction)
        stats = chat.stats
    report(plan, stats, args)
    return 0


def build_chat(args: argparse.Namespace) -> CachedChat:
    """Cache in front of the server; no server (nor key) is needed in cache replay mode."""
    from lgrl.llm import (
        CachedChat,
        CacheMode,
        DiskCache,
        OpenAIChatBackend,
        RetryPolicy,
        api_key_from_env,
        default_cache_dir,
    )

    if args.timeout <= 0 or args.max_retries < 0:
        raise InvalidOptionError("--timeout must be > 0 and --max-retries >= 0")
    mode = CacheMode.REFRESH if args.refresh else CacheMode(args.cache)
    cache = None if mode is CacheMode.OFF else DiskCache(args.cache_dir or default_cache_dir())
    backend = None
    if mode is not CacheMode.REPLAY:
        backend = OpenAIChatBackend(
            api_key=api_key_from_env(),
            base_url=args.base_url,
            timeout_s=args.timeout,
            retry=RetryPolicy(max_retries=args.max_retries),
        )
    return CachedChat(backend, cache, mode)


def report(plan: Plan, stats: CallStats, args: argparse.Namespace) -> None:
    """The plan on stdout (JSON or text); call counts go to stderr with --json to keep it pure."""
    from lgrl.planning.store import save_plan
    from lgrl.planning.text import render_plan

    if args.out:
        save_plan(plan, args.out)
    notes = [f"LLM calls: {stats.calls} (cache hits: {stats.hits}, sent: {stats.sent})"]
    if args.out:
        notes.append(f"wrote {args.out}")
    if args.json:
        print(json.dumps(plan.to_json_dict(), indent=2, ensure_ascii=False))
        print("\n".join(notes), file=sys.stderr)
    else:
        print(render_plan(plan))
        print("\n".join(notes))
