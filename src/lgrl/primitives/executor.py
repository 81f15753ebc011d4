"""The LLM-only base policy: executes a plan's steps for N envs at once.

Every env runs its own copy of a small state machine (current step, phase within it, chosen
alternative, goal), stored as (N, ...) tensors; one call to :meth:`PlanExecutor.act` advances all of
them with masked tensor operations, looping only over the plan's few steps, never over envs.

The executor knows no primitive by name: each step's primitive (:mod:`lgrl.primitives.base`)
gives its goals, phase table, transitions and end test. Per phase, the target is the step's EE goal
moved back along its approach direction by the phase row's distance, with the row's gripper
command and speed class; the tables are built once, so a control step costs the same for any plan.
When a step starts in some envs, its alternatives are parsed into goals and a *chooser* picks one
per env (the affordance selector during RL; uniform or fixed for the LLM-only baseline). After the
last step the policy holds its final target.

A control step is two calls: :meth:`PlanExecutor.advance` moves the state machines on the new
state (phase ends, step starts, targets), :meth:`PlanExecutor.command` turns each env's target into
the PD action. ``command`` takes an optional per-env *target correction* (a world-frame translation
and rotation vector, :func:`corrected_target`): a goal residual moves the target the PD controller
tracks, and the next ``advance`` judges "reached" against the corrected target, so a phase ends
where the corrected target is, not where the plan put it. :meth:`PlanExecutor.act` is both calls
with no correction: the LLM-only base policy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

from lgrl.control.ik import ReachScale
from lgrl.envs.adapters import TaskAdapter
from lgrl.envs.state import TaskState
from lgrl.geometry import axis_angle_to_quat, normalize, quat_multiply
from lgrl.planning.plan import Plan
from lgrl.primitives.base import Phase, Primitive, StepContext
from lgrl.primitives.config import ExecutorConfig
from lgrl.primitives.pd import pd_action
from lgrl.primitives.registry import primitive_of

#: chooser(step index, env indices (B,), candidate EE goals (B, m, 7)) -> alternative (B,)
Chooser = Callable[[int, torch.Tensor, torch.Tensor], torch.Tensor]

_SPEED_CLASSES = ("free", "fine", "insert")


def first_alternative(primitive: int, env_idx: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
    return torch.zeros(len(env_idx), dtype=torch.long, device=goals.device)


def corrected_target(target: torch.Tensor, correction: torch.Tensor | None) -> torch.Tensor:
    """``target`` (N, 7) moved by ``correction`` (N, 6): translated by its first three entries (m,
    world frame) and turned by its last three (a world-frame rotation vector, rad) about its own
    position. None or a zero correction returns the target unchanged."""
    if correction is None:
        return target
    rotvec = correction[:, 3:6].to(target)
    turned = normalize(quat_multiply(axis_angle_to_quat(rotvec), target[:, 3:7]))
    # Bit for bit the target where there is no turn (a zero residual is the base policy).
    still = (rotvec == 0).all(dim=-1, keepdim=True)
    quat = torch.where(still, target[:, 3:7], turned)
    return torch.cat([target[:, :3] + correction[:, :3].to(target), quat], dim=-1)


class PlanExecutor:
    """Batched state machine over a validated :class:`Plan`."""

    def __init__(
        self,
        plan: Plan,
        adapter: TaskAdapter,
        num_envs: int,
        config: ExecutorConfig | None = None,
        chooser: Chooser = first_alternative,
        device: torch.device | str = "cpu",
        *,
        control_dt: float,
    ):
        self.plan = plan
        self.adapter = adapter
        self.robot = adapter.robot
        self.config = config or ExecutorConfig()
        self.mapping = self.config.mapping(control_dt)
        self.chooser = chooser
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.steps = list(plan.primitives)
        self.primitives: list[Primitive[Any, Any, Any]] = [primitive_of(s) for s in self.steps]
        overrides = self.config.primitive_params
        self.params = [p.make_params(overrides.get(p.name, {})) for p in self.primitives]
        self.num_primitives = len(self.steps)
        self._objects = [s.object for s in self.steps]
        self.num_alternatives = [len(s.alternatives) for s in self.steps]
        n, d = num_envs, self.device
        self.primitive = torch.zeros(n, dtype=torch.long, device=d)
        self.phase = torch.zeros(n, dtype=torch.long, device=d)
        self.phase_steps = torch.zeros(n, dtype=torch.long, device=d)
        self.chosen = torch.zeros(n, self.num_primitives, dtype=torch.long, device=d)
        self.goal = torch.zeros(n, 7, device=d)  # EE goal of the current step
        self.approach = torch.zeros(n, 3, device=d)  # unit direction of the final approach
        self.previous_object = torch.zeros(n, 3, device=d)
        self.target = torch.zeros(n, 7, device=d)  # intermediate target of the current phase
        self.gripper_goal = torch.full((n,), self.robot.gripper_open, device=d)
        #: Per-env values the plan's primitives keep (e.g. a transport's object goal).
        self.slots: dict[str, torch.Tensor] = {}
        for primitive in self.primitives:
            for name, width in primitive.slot_widths.items():
                self.slots.setdefault(name, torch.zeros(n, width, device=d))
        #: (N,) True where the last action was a guarded (slow, precise) approach.
        self.guarded = torch.zeros(n, dtype=torch.bool, device=d)
        #: (N,) True where the current phase lets the policy open the gripper
        #: (``PhaseRow.policy_release``), and where the last applied action did so: set by the
        #: driver that applies residuals (:meth:`note_applied`).
        self.policy_release = torch.zeros(n, dtype=torch.bool, device=d)
        self.policy_opened = torch.zeros(n, dtype=torch.bool, device=d)
        self._tables = self._phase_tables()
        #: Number of times step j has started in any env (for logging).
        self.starts = torch.zeros(self.num_primitives, dtype=torch.long)
        #: Per env, the fraction of the commanded arm step sent (shrunk where the arm's IK
        #: fails; ``lgrl.rollout`` counts those steps per episode).
        self.reach = ReachScale(n, d)
        #: (N, 6) the target correction of the last :meth:`command` (zero: none), against which
        #: the next :meth:`advance` measures whether the target was reached.
        self.correction = torch.zeros(n, 6, device=d)
        # Filled by advance() for the command() that follows it.
        self._tcp = torch.zeros(n, 7, device=d)
        self._speeds = torch.zeros(n, device=d)
        self._error: tuple[torch.Tensor, torch.Tensor] | None = None
        self._reach_known = False

    # ------------------------------------------------------------------ public API
    @property
    def finished(self) -> torch.Tensor:
        """(N,) True where every step has completed."""
        return self.primitive >= self.num_primitives

    def note_applied(self, action: torch.Tensor) -> None:
        """The action (N, 7) actually sent to the env: where the phase lets the policy release
        and it commanded the gripper open, the next :meth:`act` ends the phase as a release."""
        opened = action[:, self.robot.gripper_index].to(self.device) > 0.0
        self.policy_opened = self.policy_release & opened

    def reset(self, state: TaskState, mask: torch.Tensor | None = None) -> None:
        """Start the plan from its first step in the envs of ``mask`` (all when None)."""
        if mask is None:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        idx = mask.nonzero().reshape(-1)
        if len(idx) == 0:
            return
        self.primitive[idx] = 0
        self.chosen[idx] = 0
        self.correction[idx] = 0.0
        self.reach.reset(idx)
        self._start_steps(idx, state)
        self._refresh_targets()

    def act(self, state: TaskState) -> torch.Tensor:
        """Advance every env's state machine on ``state`` and return base actions (N, 7)."""
        self.advance(state)
        return self.command()

    def advance(self, state: TaskState) -> None:
        """Move every env's state machine on ``state``: track goals, end phases and steps (judged
        against the target as corrected by the last :meth:`command`), start the next steps."""
        ctx = self._context(state)
        for j, (primitive, step, params) in enumerate(self._bound()):
            primitive.track(step, ctx, self.primitive == j, params)
        self._refresh_targets()
        changed = self._advance(state, ctx)
        if changed:
            self._refresh_targets()
        current = self.primitive.clamp(max=self.num_primitives - 1)
        speed_class = torch.where(self.finished, 0, self._tables["speed"][current, self.phase])
        self.guarded = speed_class > 0
        release = self._tables["release"][current, self.phase]
        # The policy may release once the held object is blocked (in contact) while the descent
        # goes on: stalled for a step, not just arrived at the phase's start (an early release
        # drops the object from the pre-place pose, which a critic that has rarely seen one
        # cannot know).
        tol = self.config.tolerances
        blocked = (self.phase_steps >= tol.stall_steps) & (ctx.object_speed < tol.stall_tolerance)
        self.policy_release = release & blocked & ~self.finished
        self.policy_opened = torch.zeros_like(self.policy_opened)  # read by this step only
        self._speeds = self._speed_values()[speed_class]
        self._tcp = ctx.tcp
        # Unchanged phases keep the targets the transitions were measured against (reused by an
        # uncorrected command only where they were measured without a correction).
        reuse = not changed and not bool(self.correction.any())
        self._error = ctx.error if reuse else None
        self.phase_steps += 1
        self._note_reach(state)

    def command(self, correction: torch.Tensor | None = None) -> torch.Tensor:
        """The PD action (N, 7) towards each env's current target, moved by ``correction`` (N, 6;
        :func:`corrected_target`), on the state of the last :meth:`advance`."""
        if correction is None:
            self.correction.zero_()
        else:
            self.correction = correction.to(self.device)
        axis = torch.where(
            self.guarded.unsqueeze(-1), self.approach, torch.zeros_like(self.approach)
        )
        action = pd_action(
            self.mapping,
            self.config.gains,
            self._tcp,
            corrected_target(self.target, correction),
            self.gripper_goal,
            self._speeds,
            approach_axis=axis,
            error=self._error if correction is None else None,
        )
        return self.reach.apply(action, self.robot) if self._reach_known else action

    def _note_reach(self, state: TaskState) -> None:
        """Near the edge of the arm's reach a full step's IK can fail where a shorter one
        succeeds (:mod:`lgrl.control.ik`): the arm's step shrinks there (:class:`ReachScale`)."""
        flag = state.get("ik_failed")
        self._reach_known = flag is not None  # not in a state made without the simulator (tests)
        if flag is not None:
            self.reach.update(flag.reshape(-1).to(self.device) > 0.5)

    @property
    def release_table(self) -> torch.Tensor:
        """(P, phases) bool: where each step's phase lets the policy open the gripper."""
        return self._tables["release"]

    def scoring_gripper(self, j: int) -> float:
        """Gripper goal the critic sees when scoring step j's alternatives."""
        return self.primitives[j].scoring_gripper(self.steps[j], self.params[j], self.robot)

    def reward(self, state: TaskState, config: Any) -> torch.Tensor:
        """(N,) intrinsic reward of each env's current step (the last one once finished)."""
        current = self.primitive.clamp(max=self.num_primitives - 1)
        reward = torch.zeros(self.num_envs, device=self.device)
        for j, (primitive, step, _) in enumerate(self._bound()):
            here = current == j
            if here.any():
                value = primitive.reward(step, state, self.goal, self.slots, config)
                reward = torch.where(here, value.to(self.device), reward)
        return reward

    # ------------------------------------------------------------------ internals
    def _bound(self) -> list[tuple[Primitive[Any, Any, Any], Any, Any]]:
        return list(zip(self.primitives, self.steps, self.params, strict=True))

    def _object_positions(self, state: TaskState) -> torch.Tensor:
        """Position (N, 3) of the object the current step manipulates (last one when done)."""
        out = torch.zeros(self.num_envs, 3, device=self.device)
        current = self.primitive.clamp(max=self.num_primitives - 1).unsqueeze(-1)
        for j, name in enumerate(self._objects):
            position = state.object_pose(name)[:, :3].to(self.device)
            out = torch.where(current == j, position, out)
        return out

    def _context(self, state: TaskState) -> StepContext:
        objects = self._object_positions(state)
        return StepContext(
            state=state,
            tcp=state.tcp_pose.to(self.device),
            phase=self.phase,
            phase_steps=self.phase_steps,
            object_position=objects,
            object_speed=(objects - self.previous_object).norm(dim=-1),
            opening=state.gripper_opening.to(self.device),
            policy_opened=self.policy_opened,
            approach=self.approach,
            goal=self.goal,
            slots=self.slots,
            tolerances=self.config.tolerances,
            robot=self.robot,
        )

    def _start_steps(self, idx: torch.Tensor, state: TaskState) -> None:
        """Parse the alternatives of each env's current step, choose one, set goals and slots."""
        for j, (primitive, step, params) in enumerate(self._bound()):
            sub = idx[self.primitive[idx] == j]
            if len(sub) == 0:
                continue
            self.starts[j] += len(sub)
            part = state.index(sub.to(state.tcp_pose.device))
            tcp = part.tcp_pose.to(self.device)
            found = primitive.candidates(step, self.adapter.frames(part), part, tcp, params)
            choice = self.chooser(j, sub, found.goals).to(self.device)
            rows = torch.arange(len(sub), device=self.device)
            self.goal[sub] = found.goals[rows, choice]
            self.approach[sub] = found.approach[rows, choice]
            for name, value in found.slots.items():
                value = value.to(self.device)
                self.slots[name][sub] = value[rows, choice] if value.dim() == 3 else value
            self.chosen[sub, j] = choice
        self.phase[idx] = Phase.PRE
        self.policy_opened[idx] = False
        self.phase_steps[idx] = 0
        self.previous_object[idx] = self._object_positions(state)[idx]

    def _phase_tables(self) -> dict[str, torch.Tensor]:
        """(P, 4) tables per step and phase: offset back along the approach, gripper command and
        speed class: the whole phase logic of the targets, indexed by env."""
        shape = (self.num_primitives, len(Phase))
        distance, gripper = torch.zeros(shape), torch.zeros(shape)
        speed = torch.zeros(shape, dtype=torch.long)
        release = torch.zeros(shape, dtype=torch.bool)
        for j, (primitive, step, params) in enumerate(self._bound()):
            rows = primitive.phase_rows(step, params, self.robot)
            for phase in Phase:
                row = rows[phase]
                distance[j, phase], gripper[j, phase] = row.distance, row.gripper
                speed[j, phase] = _SPEED_CLASSES.index(row.speed)
                release[j, phase] = row.policy_release
        tables = {"distance": distance, "gripper": gripper, "speed": speed, "release": release}
        return {k: v.to(self.device) for k, v in tables.items()}

    def _speed_values(self) -> torch.Tensor:
        gains = self.config.gains
        values = (gains.max_speed, gains.fine_speed, gains.insert_speed)
        return torch.tensor(values, device=self.device)

    def _refresh_targets(self) -> None:
        """Intermediate target pose and gripper command of every env's current phase (envs past
        the last step keep theirs)."""
        active = ~self.finished
        j = self.primitive.clamp(max=self.num_primitives - 1)
        distance = self._tables["distance"][j, self.phase].unsqueeze(-1)
        target = self.goal.clone()
        target[:, :3] -= self.approach * distance
        self.target = torch.where(active.unsqueeze(-1), target, self.target)
        gripper = self._tables["gripper"][j, self.phase]
        self.gripper_goal = torch.where(active, gripper, self.gripper_goal)

    def _advance(self, state: TaskState, ctx: StepContext) -> bool:
        """Phase transitions on the current state; starts the next step where one ended.

        Returns whether any env changed phase or step (its targets need refreshing)."""
        # The targets as refreshed after tracking moved the goals, where the last command moved them.
        ctx.measure(corrected_target(self.target, self.correction))
        for j, (primitive, step, params) in enumerate(self._bound()):
            here = self.primitive == j
            if here.any():
                primitive.advance(step, ctx, here, params)
        done = ctx.done
        changed = ctx.next_phase != self.phase
        self.phase = ctx.next_phase
        self.phase_steps[changed] = 0
        finished_last = done & (self.primitive == self.num_primitives - 1)
        # Finishing the last step: keep holding its final target (phase unchanged), where a goal
        # residual had moved it (from then on a correction moves the target held there).
        self.primitive[finished_last] = self.num_primitives
        held = corrected_target(self.target, self.correction)
        self.target = torch.where(finished_last.unsqueeze(-1), held, self.target)
        advance = done & ~finished_last
        # Where the object is now, for the next step's "static" test; a step that starts here
        # measures its own object in _start_steps.
        self.previous_object = torch.where(
            advance.unsqueeze(-1), self.previous_object, ctx.object_position
        )
        if advance.any():
            self.primitive[advance] += 1
            self._start_steps(advance.nonzero().reshape(-1), state)
        return bool((changed | done).any())
