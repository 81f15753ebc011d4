"""Stored plans: the shipped reference plans, and loading/saving plan files with full validation.

Training reads a plan from here and makes no LLM call. A file is trusted no more than an LLM answer:
it is checked against the schema and against the task's scene, and any problem is one line.
"""

from __future__ import annotations

import json
import os
from importlib.resources import files
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from lgrl.envs.scene import SceneDescription
from lgrl.errors import LgrlError
from lgrl.fileio import TextTooLongError, atomic_write_text, read_text_at_most
from lgrl.jsontext import DuplicateKeyError, undecodable, unique_keys
from lgrl.planning.plan import Plan, plan_problems
from lgrl.planning.plan_sets import DEFAULT_PLAN_SET, PLAN_SETS
from lgrl.planning.schemas import describe_validation_error


class PlanFileError(LgrlError, ValueError):
    """A plan file that is missing, not JSON, not a plan, or names what the scene lacks."""


def shipped_plans_dir() -> Path:
    """Where the built-in ManiSkill tasks keep their plans (``TaskAdapter.plan_data``'s default)."""
    return Path(str(files("lgrl.planning") / "plans"))


def shipped_plan_path(task_id: str) -> Path:
    """The plan file of a built-in task."""
    return shipped_plans_dir() / f"{task_id}.json"


def plan_source(task_id: str, plan: str | None = None, plan_set: str = DEFAULT_PLAN_SET) -> str:
    """What :func:`load_plan` should read for a run: ``plan`` (a file) if given, else the plan of
    ``task_id`` in the shipped ``plan_set``."""
    if plan_set not in PLAN_SETS:
        raise PlanFileError(f"unknown plan set {plan_set!r}; choose from {', '.join(PLAN_SETS)}")
    if plan is not None:
        if plan_set != DEFAULT_PLAN_SET:
            raise PlanFileError(
                f"--plan {plan} and --plan-set {plan_set} both name a plan; give one of them"
            )
        return plan
    if plan_set == DEFAULT_PLAN_SET:
        return task_id
    path = shipped_plans_dir() / plan_set / f"{task_id}.json"
    if not path.is_file():
        have = sorted(p.stem for p in path.parent.glob("*-v*.json"))
        raise PlanFileError(
            f"the {plan_set} plan set has no plan for {task_id} (it covers {', '.join(have)}); "
            "use --plan-set reference"
        )
    return str(path)


def plan_to_json(plan: Plan) -> str:
    """The file format: the plan's dict, indented, with a trailing newline."""
    return json.dumps(plan.to_json_dict(), indent=2, ensure_ascii=False) + "\n"


def save_plan(plan: Plan, path: str | os.PathLike[str]) -> Path:
    """Write ``plan`` atomically (a reader never sees half a file)."""
    try:
        return atomic_write_text(path, plan_to_json(plan))
    except OSError as err:
        raise PlanFileError(f"cannot write plan file {path}: {err.strerror or err}") from None


def scene_for_task(task_id: str) -> SceneDescription:
    """The scene of a registered task; :class:`UnknownTaskError` otherwise."""
    from lgrl.envs.registry import get_adapter  # the registry pulls in every adapter: import late

    return get_adapter(task_id).scene()


def validate_plan(data: object, source: str, scene: SceneDescription | None = None) -> Plan:
    """Plan from parsed JSON, checked against ``scene`` (default: the scene of the plan's task)."""
    try:
        plan = Plan.model_validate(data)
    except ValidationError as err:
        raise PlanFileError(
            f"{source} is not a valid plan: {describe_validation_error(err)}"
        ) from None
    scene = scene or scene_for_task(plan.task)
    if problems := plan_problems(scene, plan):
        raise PlanFileError(
            f"{source} does not fit the {scene.task_id} scene: {'; '.join(problems)}"
        )
    return plan


def load_plan(
    task_or_path: str | os.PathLike[str],
    scene: SceneDescription | None = None,
    expected_task: str | None = None,
) -> Plan:
    """A validated plan from a file path, or the shipped plan of a task id (a name that is
    neither path-like nor an existing file).

    ``expected_task``: the task the caller runs; a plan made for another task is refused, naming
    both (before the scene checks, whose messages would be confusing for the wrong scene).
    """
    text = os.fspath(task_or_path)
    as_path = isinstance(task_or_path, os.PathLike) or text.endswith(".json") or os.sep in text
    if as_path or Path(text).is_file():
        data, source = _read_plan_file(Path(text)), f"plan file {text}"
    else:
        data, source = _shipped_plan_data(text), f"the shipped plan of {text}"
        expected_task = expected_task or text
    claimed = data.get("task") if isinstance(data, dict) else None
    if expected_task is not None and isinstance(claimed, str) and claimed != expected_task:
        raise PlanFileError(
            f"{source} was made for task {claimed!r}, not {expected_task!r}; "
            f"pass a plan for {expected_task} (or run {claimed})"
        )
    return validate_plan(data, source, scene)


#: A plan file is a few kB; far more is not a plan (or a device such as /dev/zero).
MAX_PLAN_FILE_CHARS = 1_000_000


def _read_plan_file(path: Path) -> Any:
    try:
        text = read_text_at_most(path, MAX_PLAN_FILE_CHARS)
    except FileNotFoundError:
        raise PlanFileError(f"plan file {path} does not exist") from None
    except TextTooLongError:
        raise PlanFileError(
            f"plan file {path} is longer than {MAX_PLAN_FILE_CHARS} characters: not a plan"
        ) from None
    except UnicodeDecodeError as err:
        raise PlanFileError(
            f"plan file {path} is not UTF-8 text (it holds the byte 0x{err.object[err.start]:02x}"
            f"); save it as UTF-8, e.g. `iconv -f latin1 -t utf-8 {path} > NEW.json`"
        ) from None
    except OSError as err:
        raise PlanFileError(f"cannot read plan file {path}: {err}") from None
    if text.startswith("\ufeff"):
        raise PlanFileError(
            f"plan file {path} starts with a byte-order mark (U+FEFF), which JSON does not "
            f"take; save it as UTF-8 without one, e.g. `sed -i '1s/^\\xEF\\xBB\\xBF//' {path}`"
        )
    try:
        return json.loads(text, object_pairs_hook=unique_keys)
    except DuplicateKeyError as err:
        raise PlanFileError(f"plan file {path} is ambiguous: {err}") from None
    except json.JSONDecodeError as err:
        raise PlanFileError(f"plan file {path} is not JSON: {err}") from None
    except (RecursionError, ValueError) as err:
        raise PlanFileError(f"plan file {path} is not usable JSON: {undecodable(err)}") from None


def _shipped_plan_data(task_id: str) -> Any:
    from lgrl.envs.registry import get_adapter  # the registry pulls in every adapter: import late

    adapter = get_adapter(task_id)  # unknown task ids fail here, naming the known ones
    try:
        return adapter.plan_data()
    except FileNotFoundError:
        raise PlanFileError(
            f"no shipped plan for {task_id}; make one with: lgrl plan {task_id} --llm openai --out FILE"
        ) from None
    except (OSError, ValueError) as err:
        raise PlanFileError(f"the shipped plan of {task_id} cannot be read: {err}") from None
