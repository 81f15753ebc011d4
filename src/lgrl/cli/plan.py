"""``lgrl plan``: show a task's stored plan, or make a new one with an LLM.

``--llm replay`` (the default) reads the shipped plan (or ``--plan FILE``) and makes no LLM call.
``--llm openai`` runs the three planners against any OpenAI-compatible server, with the disk cache
in front (``--cache``/``--refresh``); ``--llm local`` runs them on a GGUF model in this process
(:mod:`lgrl.llm.local`); ``--cache replay`` re-runs them offline from the cache alone.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lgrl.cli._args import (
    add_overwrite_option,
    at_least,
    check_overwrite,
    non_empty,
    output_dir,
    output_file,
    plain_name,
    positive_float,
)
from lgrl.errors import InvalidOptionError
from lgrl.planning.plan_sets import DEFAULT_PLAN_SET, PLAN_SETS

if TYPE_CHECKING:  # the LLM client (openai) and torch load only when a plan is made
    from lgrl.llm import CachedChat, CallStats
    from lgrl.planning.plan import Plan

DEFAULT_MODEL = "gpt-4o"
#: The values of :class:`lgrl.llm.CacheMode` (spelt out so that ``--help`` imports no client).
CACHE_MODES = ("use", "refresh", "off", "replay")
#: The variables :func:`lgrl.llm.api_key_from_env` reads, in order.
API_KEY_ENV_VARS = ("LGRL_LLM_API_KEY", "OPENAI_API_KEY")


def add_plan_set_option(p: argparse._ActionsContainer) -> None:
    """``--plan-set``: which shipped plans a command reads when no ``--plan`` file is given."""
    p.add_argument(
        "--plan-set",
        choices=PLAN_SETS,
        default=None,
        metavar="SET",
        help="shipped plans: reference or gpt4o (default: reference)",
    )


#: What ``--llm local`` is, in the ``--llm`` help of a command that has the room to say it.
LOCAL_LLM_HELP = (
    "; local: the same with a GGUF model run in this process by llama.cpp (no server, no key; "
    "the embedded SmolLM2-135M unless --model FILE.gguf)"
)


def add_llm_options(p: argparse._ActionsContainer, llm_help: str, deadline_covers: str) -> None:
    """The options of every command that can ask an LLM: which one, where, its cache, and how
    long it may take (``deadline_covers``: what ``--deadline`` bounds, e.g. "the planning of a
    task")."""
    p.add_argument(
        "--llm",
        choices=("replay", "openai", "local"),
        default="replay",
        help=llm_help,
    )
    p.add_argument(
        "--base-url",
        default=os.environ.get("LGRL_LLM_BASE_URL"),
        metavar="URL",
        help="server (default: $LGRL_LLM_BASE_URL, else OpenAI)",
    )
    p.add_argument(
        "--model",
        type=plain_name,
        metavar="NAME",
        help=f"name or .gguf (default: $LGRL_LLM_MODEL, else {DEFAULT_MODEL})",
    )
    p.add_argument(
        "--cache",
        choices=CACHE_MODES,
        default="use",
        help="refresh: ask again; replay: offline (default: use)",
    )
    p.add_argument("--refresh", action="store_true", help="same as --cache refresh")
    p.add_argument(
        "--cache-dir",
        type=output_dir,
        help="LLM cache (default: $LGRL_CACHE_DIR/llm, else ~/.cache/lgrl/llm)",
    )
    p.add_argument(
        "--timeout",
        type=positive_float,
        default=120.0,
        metavar="S",
        help="seconds per LLM request",
    )
    p.add_argument(
        "--max-retries",
        type=at_least(0, MAX_RETRIES),
        default=3,
        help=f"retries per request, at most {MAX_RETRIES}",
    )
    p.add_argument(
        "--deadline",
        type=positive_float,
        metavar="S",
        help=f"seconds {deadline_covers} may take (default: no limit)",
    )


def refuse_llm_options_on_replay(args: argparse.Namespace, *more: tuple[str, bool]) -> None:
    """With ``--llm replay`` nothing asks an LLM: an option that only bounds or refreshes LLM
    calls (``more``: a command's own, as (flag, given)) is refused rather than ignored."""
    if args.llm != "replay":
        return
    given = [
        flag
        for flag, on in (
            ("--deadline", args.deadline is not None),
            ("--refresh", args.refresh),
            *more,
        )
        if on
    ]
    if given:
        raise InvalidOptionError(
            f"{given[0]} goes with --llm openai or local; --llm replay asks no LLM"
        )


#: Retries back off up to 8 s each: 20 of them are minutes of a server that keeps failing.
MAX_RETRIES = 20


def plan_instruction(text: str) -> str:
    """An instruction a plan can hold: one line of plain text within a description's length,
    refused here rather than after every LLM call has been paid for."""
    from lgrl.planning.schemas import MAX_DESCRIPTION_CHARS, one_plain_line

    stripped = non_empty(text).strip()
    if len(stripped) > MAX_DESCRIPTION_CHARS:
        raise argparse.ArgumentTypeError(
            f"is {len(stripped)} characters long; a plan's instruction holds at most "
            f"{MAX_DESCRIPTION_CHARS}"
        )
    try:
        return one_plain_line(stripped)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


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
            "LLM planners on an OpenAI-compatible server (--llm openai), cached on disk. While "
            "a call is in flight, a line every few seconds says which planner waits."
        ),
    )
    p.add_argument("task", nargs="?", help="task id, e.g. PegInsertionSide-v1 (see `lgrl tasks`)")
    p.add_argument("--all", action="store_true", help="every registered task, one after another")
    p.add_argument(
        "--table",
        action="store_true",
        help="print the LGRL paper's Table I instead of the plans: per task and primitive, how "
        "many alternatives the plan offers and their descriptions",
    )
    p.add_argument(
        "--instruction",
        type=plan_instruction,
        help="instruction for the planners (default: the task's own)",
    )
    add_llm_options(
        p,
        "replay: the stored plan, no LLM call (default); openai: plan with an "
        "OpenAI-compatible server" + LOCAL_LLM_HELP,
        "the planning of a task",
    )
    p.add_argument(
        "--schema",
        choices=("on", "off"),
        default="on",
        help="with --llm openai or local: send each answer's JSON schema, the scene's names as enums, as "
        "structured output in the first form the server takes (default on); off: the prompts alone",
    )
    p.add_argument(
        "--plan", type=Path, metavar="FILE", help="with --llm replay: read this plan file"
    )
    add_plan_set_option(p)
    p.add_argument(
        "--out", type=output_file, metavar="FILE", help="also write the plan JSON to FILE"
    )
    add_overwrite_option(p)
    p.add_argument("--json", action="store_true", help="print the plan as JSON")
    p.epilog = f"The API key is read from {' or '.join(API_KEY_ENV_VARS)}."
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lgrl.envs.registry import task_ids
    from lgrl.llm import CallStats

    if bool(args.task) == bool(args.all):
        raise InvalidOptionError("give a task id or --all (not both)")
    refuse_llm_options_on_replay(args, ("--schema off", args.schema == "off"))
    if args.all and (args.plan or args.out or args.instruction):
        raise InvalidOptionError("--all goes without --plan, --out and --instruction")
    if args.out:
        check_overwrite(args.out, args.overwrite)
    tasks = task_ids() if args.all else [args.task]
    if args.all and args.plan_set not in (None, DEFAULT_PLAN_SET):
        from lgrl.planning.store import shipped_plans_dir

        tasks = [t for t in tasks if (shipped_plans_dir() / args.plan_set / f"{t}.json").is_file()]
    plans, stats, forms = [], CallStats(), set()
    for index, task in enumerate(tasks):
        # The first task's deadline counts from the command's start (imports included).
        plan, made, form = make_plan(task, args, args.started if index == 0 else time.monotonic())
        plans.append(plan)
        stats = stats + made
        forms |= {form} if form else set()
    if args.out:
        from lgrl.planning.store import save_plan

        save_plan(plans[0], args.out)
    if args.table:
        print_table(plans, args.json)
    else:
        report(plans, args.json)
    notes = [stats.summary()]
    if forms:
        notes[0] += f"; structured output: {', '.join(sorted(forms))}"
    if args.out:
        notes.append(f"wrote {args.out}")
    print("\n".join(notes), file=sys.stderr if args.json else sys.stdout)
    return 0


def make_plan(
    task: str, args: argparse.Namespace, started: float
) -> tuple[Plan, CallStats, str | None]:
    """The task's plan as the options say: stored (replay) or made by the LLM planners; and the
    structured-output form the server took (None: none sent, or nothing sent)."""
    from lgrl.llm import CallStats
    from lgrl.planning.planners import LLMPlanner
    from lgrl.planning.store import load_plan, plan_source, scene_for_task

    scene = scene_for_task(task)
    if args.llm == "replay":
        if args.instruction:
            raise InvalidOptionError(
                "--instruction needs --llm openai or local; a stored plan keeps its own"
            )
        source = plan_source(
            task, str(args.plan) if args.plan else None, args.plan_set or DEFAULT_PLAN_SET
        )
        return load_plan(source, scene=scene, expected_task=task), CallStats(), None
    if args.plan or args.plan_set:
        raise InvalidOptionError("--plan and --plan-set need --llm replay")
    chat, model = build_chat(args)
    planner = LLMPlanner(
        chat,
        model=model,
        structured=args.schema == "on",
        deadline_s=args.deadline,
        on_wait=_print_wait,
    )
    plan = planner.plan(scene, args.instruction, started)
    return plan, chat.stats, getattr(chat.backend, "structured_form", None)


def _print_wait(title: str, waited_s: float) -> None:
    print(f"lgrl plan: the {title} is waiting for the LLM ({waited_s:.0f} s)", file=sys.stderr)


def build_chat(args: argparse.Namespace) -> tuple[CachedChat, str]:
    """Cache in front of the server (or the local model), and the model's name in requests; no
    server, key or loaded model is needed in cache replay mode."""
    from lgrl.caches import check_cache_folder
    from lgrl.llm import (
        CachedChat,
        CacheMode,
        ChatBackend,
        DiskCache,
        OpenAIChatBackend,
        RetryPolicy,
        api_key_from_env,
        default_cache_dir,
    )

    mode = CacheMode.REFRESH if args.refresh else CacheMode(args.cache)
    folder = args.cache_dir or default_cache_dir()
    cache = None if mode is CacheMode.OFF else DiskCache(check_cache_folder(folder))
    backend: ChatBackend | None = None
    if args.llm == "local":
        from lgrl.llm.local import LocalLlamaBackend, model_file, model_id

        path = model_file(args.model)
        if mode is not CacheMode.REPLAY:
            backend = LocalLlamaBackend(path)
        return CachedChat(backend, cache, mode), model_id(path)
    if mode is not CacheMode.REPLAY:
        backend = OpenAIChatBackend(
            api_key=api_key_from_env(),
            base_url=args.base_url,
            timeout_s=args.timeout,
            retry=RetryPolicy(max_retries=args.max_retries),
        )
    model = args.model or os.environ.get("LGRL_LLM_MODEL") or DEFAULT_MODEL
    return CachedChat(backend, cache, mode), model


def report(plans: list[Plan], as_json: bool) -> None:
    """The plans on stdout, as JSON (one object, or a list with --all) or as text."""
    from lgrl.planning.text import render_plan

    if as_json:
        data = [p.to_json_dict() for p in plans]
        print(json.dumps(data if len(data) > 1 else data[0], indent=2, ensure_ascii=False))
    else:
        print("\n\n".join(render_plan(p) for p in plans))


def table_rows(plans: list[Plan]) -> list[dict[str, Any]]:
    """Table I: one row per task and primitive, with its alternatives' descriptions."""
    return [
        {
            "task": plan.task,
            "step": j + 1,
            "primitive": step.signature(),
            "alternatives": [a.description for a in step.alternatives],
        }
        for plan in plans
        for j, step in enumerate(plan.primitives)
    ]


def print_table(plans: list[Plan], as_json: bool) -> None:
    rows = table_rows(plans)
    if as_json:
        print(json.dumps(rows, indent=2, ensure_ascii=False))
        return
    task_w = max(len("task"), *(len(r["task"]) for r in rows))
    prim_w = max(len("primitive"), *(len(r["primitive"]) for r in rows))
    print(f"{'task':<{task_w}}  {'primitive':<{prim_w}}  m  alternatives")
    previous = ""
    for row in rows:
        task = row["task"] if row["task"] != previous else ""
        previous = row["task"]
        first, *rest = row["alternatives"]
        count = len(row["alternatives"])
        print(f"{task:<{task_w}}  {row['primitive']:<{prim_w}}  {count}  a) {first}")
        for k, description in enumerate(rest, start=1):
            print(f"{'':<{task_w}}  {'':<{prim_w}}     {chr(ord('a') + k)}) {description}")
