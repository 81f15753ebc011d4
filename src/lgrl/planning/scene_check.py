"""Check that planner output only names what exists in the scene, and respects objects' roles.

These are the shared checks, queries of the scene description alone; each primitive's module
combines them for its own call and spec, and :mod:`lgrl.planning.plan` for a whole plan.

Each function returns a list of problems in words (empty = valid), phrased so that they can be sent
back to the LLM as they are and still make sense in a one-line error.
"""

from __future__ import annotations

from collections.abc import Sequence

from lgrl.envs.scene import DEFAULT_AXIS, REVERSED, WORLD_AXES, Role, SceneDescription


def ref_object(ref: str) -> str:
    """``'Peg.head'`` -> ``'Peg'``; a world axis has no object (``''``)."""
    return ref.partition(".")[0] if "." in ref else ""


def object_problem(scene: SceneDescription, name: str, where: str) -> list[str]:
    if name in scene.object_names():
        return []
    shown = repr(name) if name.isascii() else ascii(name)  # a look-alike letter shows as \u....
    return [f"{where}: unknown object {shown}; objects are {', '.join(scene.object_names())}"]


def keypoint_problems(
    scene: SceneDescription, ref: str, where: str, owner: str | None = None
) -> list[str]:
    """``ref`` must be ``Object.keypoint`` of the scene (of ``owner`` when given)."""
    obj, _, kp = ref.partition(".")
    if not kp:
        return [f"{where}: {ref!r} is not of the form Object.keypoint"]
    if problems := object_problem(scene, obj, where):
        return problems
    keypoints = scene.object(obj).keypoints
    if kp not in keypoints:
        return [f"{where}: {obj} has no keypoint {kp!r}; its keypoints are {', '.join(keypoints)}"]
    if owner is not None and obj != owner:
        return [f"{where}: {ref!r} must be a keypoint of {owner}, not of {obj}"]
    return []


def axis_problems(
    scene: SceneDescription,
    ref: str,
    where: str,
    owners: Sequence[str] | None = None,
    allow_world: bool = True,
    allow_default: bool = False,
) -> list[str]:
    """``ref`` must be a world axis, ``DEFAULT`` or ``Object.axis`` (of one of ``owners``), the
    first and last possibly reversed by a leading minus."""
    if ref.startswith(REVERSED):
        axis = ref[len(REVERSED) :]
        if axis == DEFAULT_AXIS or axis.startswith(REVERSED):
            return [f"{where}: {ref!r}: a minus reverses a world or object axis, once"]
        return axis_problems(scene, axis, where, owners, allow_world, allow_default)
    if ref == DEFAULT_AXIS:
        return [] if allow_default else [f"{where}: DEFAULT is not allowed here"]
    if ref in WORLD_AXES:
        if allow_world:
            return []
        owner = owners[0] if owners else "an object"
        return [f"{where}: {ref} is a world axis; name an axis of {owner}"]
    obj, _, axis = ref.partition(".")
    if not axis:
        return [
            f"{where}: {ref!r} is neither a world axis ({', '.join(WORLD_AXES)}) nor Object.axis"
        ]
    if problems := object_problem(scene, obj, where):
        return problems
    axes = scene.object(obj).axes
    if axis not in axes:
        known = ", ".join(axes) if axes else "none"
        return [f"{where}: {obj} has no axis {axis!r}; its axes are {known}"]
    if owners is not None and obj not in owners:
        allowed = " or ".join(owners) + (" or a world axis" if allow_world else "")
        return [f"{where}: {ref!r} must be an axis of {allowed}"]
    return []


def same_line(a: str, b: str) -> bool:
    """Whether two axis references lie on one line: the same axis, either one reversed, or two
    world axes that are (anti-)parallel. ``DEFAULT`` lies on no line (the primitive picks it)."""
    a, b = a.removeprefix(REVERSED), b.removeprefix(REVERSED)
    if DEFAULT_AXIS in (a, b):
        return False
    if a in WORLD_AXES and b in WORLD_AXES:
        dot = sum(x * y for x, y in zip(WORLD_AXES[a], WORLD_AXES[b], strict=True))
        return abs(dot) > 0.999
    return a == b


def role_problems(
    scene: SceneDescription, name: str, where: str, allowed: Sequence[Role], action: str
) -> list[str]:
    """``name`` must have one of the ``allowed`` roles; the message says which objects do."""
    if name not in scene.object_names():
        return []  # reported as an unknown object
    role = scene.object(name).role
    if role in allowed:
        return []
    able = [o.name for o in scene.objects if o.role in allowed]
    return [
        f"{where}: {name} has the role '{role.value}' and cannot be {action}; "
        f"objects that can: {', '.join(able) or 'none'}"
    ]


def keypoint_refs(scene: SceneDescription, owner: str) -> list[str]:
    """Every ``Object.keypoint`` of ``owner`` (what :func:`keypoint_problems` accepts for it)."""
    if owner not in scene.object_names():
        return []
    return [f"{owner}.{k}" for k in scene.object(owner).keypoints]


def axis_refs(
    scene: SceneDescription,
    owners: Sequence[str] | None = None,
    allow_world: bool = True,
    allow_default: bool = False,
) -> list[str]:
    """Every axis reference :func:`axis_problems` accepts with the same arguments, reversed
    forms included."""
    names = [o for o in (owners or scene.object_names()) if o in scene.object_names()]
    axes = list(WORLD_AXES) if allow_world else []
    axes += [f"{o}.{a}" for o in names for a in scene.object(o).axes]
    refs = axes + [f"{REVERSED}{a}" for a in axes]
    return refs + [DEFAULT_AXIS] if allow_default else refs


def objects_with_roles(scene: SceneDescription, roles: Sequence[Role]) -> list[str]:
    """The scene's objects whose role is one of ``roles``."""
    return [o.name for o in scene.objects if o.role in roles]
