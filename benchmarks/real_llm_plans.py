"""Plan every LGRL task with a real model, through llama.cpp's server and in this process, with the
answer schema sent and not, and measure what each valid plan is worth (issue 21's table).

    .venv/bin/python benchmarks/real_llm_plans.py --out DIR           # 7 tasks x 2 ways x schema on/off
    .venv/bin/python benchmarks/real_llm_plans.py --out DIR --tasks PickCube-v1 --ways local

The model is the embedded SmolLM2-135M-Instruct unless ``--model FILE.gguf``. Each row: the plan
is valid (it passed the schema and every scene check) or the one-line error the user would see;
planner queries, LLM calls and re-asks; tokens in and out; seconds of planning; and for a valid
plan its LLM-only success (the base policy, zero residual, alternatives drawn uniformly) over
``--episodes`` episodes beside the reference plan's on the same episodes. Nothing is cached: the
calls, tokens and seconds are the model's. A finished row is kept in ``DIR/rows/`` and read back,
so the script can be stopped and started again. One seed, a shared 2-core machine: seconds vary
with the load.
"""

from __future__ import annotations

import argparse
import json
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from lgrl.envs.registry import get_adapter, task_ids
from lgrl.errors import LgrlError
from lgrl.fileio import atomic_write_text
from lgrl.llm import CachedChat, CacheMode, ChatBackend, OpenAIChatBackend
from lgrl.llm.local import LocalLlamaBackend, model_file, model_id
from lgrl.llm.server import LlamaServer
from lgrl.planning import LLMPlanner, Plan, load_plan
from lgrl.planning.store import scene_for_task
from lgrl.rl.seeding import EVAL_SEED_BASE
from lgrl.train.evaluate import evaluate, make_eval_env

WAYS = ("server", "local")
SCHEMA = ("on", "off")


def llm_only(task: str, plan: Plan, episodes: int) -> float:
    profile = get_adapter(task).profile()
    with make_eval_env(task, plan, profile.episode_steps, profile.residual, None, seed=0) as env:
        # The trainers' evaluation episodes of seed 0.
        return evaluate(env, None, episodes, seed=EVAL_SEED_BASE).success_rate


def reference_llm_only(task: str, episodes: int, rows_dir: Path) -> float:
    """The reference plan's LLM-only success, measured once and kept beside the rows."""
    file = rows_dir / f"{task}-reference-llm-only-{episodes}.json"
    if file.exists():
        success: float = json.loads(file.read_text())["llm_only"]
        return success
    print(f"LLM-only with the reference plan of {task}", flush=True)
    success = llm_only(task, load_plan(task), episodes)
    atomic_write_text(file, json.dumps({"llm_only": success}))
    return success


def plan_row(
    task: str, chat: ChatBackend, model: str, schema: str, deadline_s: float
) -> dict[str, Any]:
    cached = CachedChat(chat, None, CacheMode.OFF)
    planner = LLMPlanner(cached, model=model, structured=schema == "on", deadline_s=deadline_s)
    started = time.monotonic()
    row: dict[str, Any] = {}
    try:
        plan = planner.plan(scene_for_task(task))
        row["plan"] = plan.to_json_dict()
    except LgrlError as err:  # PlanningError, or an LLM error: the user's one line
        row["error"] = str(err)
    stats = cached.stats
    row |= {
        "seconds": round(time.monotonic() - started, 1),
        "queries": planner.queries,
        "calls": planner.calls,
        "reasks": planner.reasks,
        "prompt_tokens": stats.prompt_tokens,
        "completion_tokens": stats.completion_tokens,
        # The form the backend settled on; with the schema off none was sent.
        "structured_form": getattr(chat, "structured_form", None) if schema == "on" else None,
    }
    return row


def cell(row: dict[str, Any], reference: float | None) -> list[str]:
    valid = "yes" if "plan" in row else f"no: {row['error'][:120]}"
    success = "—"
    if "llm_only" in row:
        success = f"{row['llm_only']:.2f} (reference {reference:.2f})"
    return [
        valid, f"{row['calls']} / {row['reasks']}",
        f"{row['prompt_tokens']} / {row['completion_tokens']}", f"{row['seconds']:.0f}", success,
    ]  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for the finished rows")
    parser.add_argument("--tasks", nargs="+", default=None, help="default: every LGRL task")
    parser.add_argument("--ways", nargs="+", choices=WAYS, default=list(WAYS))
    parser.add_argument("--schema", nargs="+", choices=SCHEMA, default=list(SCHEMA))
    parser.add_argument("--model", default=None, help="a GGUF file (default: the embedded model)")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--deadline", type=float, default=900.0, help="seconds per task's plan")
    args = parser.parse_args()
    tasks = args.tasks or task_ids()
    path = model_file(args.model)
    name = model_id(path)
    rows_dir = args.out / "rows"
    rows_dir.mkdir(parents=True, exist_ok=True)
    references = {t: reference_llm_only(t, args.episodes, rows_dir) for t in tasks}
    lines = [
        f"model: {name}",
        "| task | way | schema | valid | calls / re-asks | tokens in / out | s | LLM-only |",
        "|---|---|---|---|---|---|---|---|",
    ]
    with ExitStack() as stack:
        backends: dict[str, ChatBackend] = {}
        for way in args.ways:
            if way == "server":
                server = stack.enter_context(LlamaServer(args.model))
                backends[way] = OpenAIChatBackend(api_key="local", base_url=server.base_url)
            else:
                backends[way] = LocalLlamaBackend(path)
        for task in tasks:
            for way, chat in backends.items():
                for schema in args.schema:
                    file = rows_dir / f"{task}-{way}-schema-{schema}.json"
                    if file.exists():
                        row = json.loads(file.read_text())
                    else:
                        print(f"planning {task} ({way}, schema {schema})", flush=True)
                        row = plan_row(task, chat, name, schema, args.deadline)
                        if "plan" in row:
                            plan = Plan.model_validate(row["plan"])
                            row["llm_only"] = llm_only(task, plan, args.episodes)
                        row["reference_llm_only"] = references[task]
                        atomic_write_text(file, json.dumps(row, indent=1))
                    lines.append(
                        "| " + " | ".join([task, way, schema, *cell(row, references[task])]) + " |"
                    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
