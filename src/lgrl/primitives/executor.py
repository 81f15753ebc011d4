"""The LLM-only base policy: executes a plan's pick / transport primitives for N envs at once.

Every env runs its own copy of a small state machine (current primitive, phase within it, chosen
alternative, goal), stored as (N, ...) tensors; one call to :meth:`PlanExecutor.act` advances all of
them with masked tensor operations, looping only over the plan's few primitives, never over envs.

Phases. ``pick``: PRE (above the grasp, along the approach axis, gripper open) -> APPROACH (to the
grasp pose at fine speed) -> GRIP (close for a few steps) -> LIFT (back along the approach axis); it
ends when the object has moved ``pick_done_lift`` along the lift direction, and it starts over
when the fingers close on nothing. ``transport``: DEFAULT moves the held object to its goal and ends
when it is reached and static; PLACE goes through a pre-place pose, descends at fine speed, opens the
gripper and retreats; INSERT stops short of the goal along the approach axis, waits there until the
held object is aligned within ``insert_tolerance`` / ``insert_rotation_tolerance``, then slides in at
``insert_speed``. While a transport moves, its EE goal follows the object through the grasp as it is
now (closed loop on the object, not the hand); fine approaches cap speed only along their approach
axis. After the last primitive the policy holds its final target.

When a primitive starts in some envs, its alternatives are parsed into goals and a *chooser* picks
one per env (the affordance selector during RL; uniform or first for the LLM-only baseline).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum

import torch

from lgrl.control import GRIPPER_CLOSED, GRIPPER_OPEN, EEDeltaPoseMapping
from lgrl.envs.adapters import TaskAdapter
from lgrl.envs.state import TaskState
from lgrl.geometry import pose_compose, pose_inverse, quat_angle_between, quat_apply
from lgrl.planning.parser import grasp_offset, pick_goal, transport_goal
from lgrl.planning.schemas import PickStep, Plan, TransportMode, TransportStep
from lgrl.primitives.pd import PDGains, pd_action, pose_error

#: chooser(primitive index, env indices (B,), candidate EE goals (B, m, 7)) -> alternative (B,)
Chooser = Callable[[int, torch.Tensor, torch.Tensor], torch.Tensor]


class Phase(IntEnum):
    PRE = 0
    APPROACH = 1
    GRIP = 2  # pick: closing; transport PLACE: opening
    LIFT = 3  # pick: lifting; transport PLACE: retreating


@dataclass(frozen=True)
class ExecutorConfig:
    """Distances in metres, tolerances in metres / radians, durations in control steps."""

    pre_grasp_distance: float = 0.05
    lift_distance: float = 0.10
    pick_done_lift: float = 0.04
    pre_place_distance: float = 0.04
    #: Must exceed the hole's depth (ManiSkill's peg half-lengths reach 0.125 m).
    pre_insert_distance: float = 0.16
    retreat_distance: float = 0.05
    reach_tolerance: float = 0.012
    fine_tolerance: float = 0.006
    rotation_tolerance: float = 0.2
    #: INSERT enters the hole only once the held object is this well aligned (the hole's clearance
    #: is 3 mm, and a 0.02 rad tilt moves a peg head 0.2 m from the TCP by 4 mm).
    insert_tolerance: float = 0.003
    insert_rotation_tolerance: float = 0.02
    #: Leaving the pre-contact pose needs only this; the rotation finishes during the approach.
    #: Rotating is the slowest motion (pd_ee_delta_pose turns at most ~0.8 rad/s).
    pre_rotation_tolerance: float = 0.4
    grip_steps: int = 2
    release_steps: int = 2
    #: Object displacement per step below which it counts as static.
    static_tolerance: float = 0.003
    #: Gripper opening (m) below which closed fingers hold nothing.
    empty_grip_opening: float = 0.004
    #: A transport follows its object through the current grasp only while the grasp stays this
    #: close (m, rad) to the one measured at its start: beyond, the object was dropped or is stuck
    #: while the fingers slide on, and following it would chase the goal away.
    max_grasp_drift: float = 0.02
    max_grasp_turn: float = 0.3
    gains: PDGains = field(default_factory=PDGains)


def first_alternative(primitive: int, env_idx: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
    return torch.zeros(len(env_idx), dtype=torch.long, device=goals.device)


def uniform_chooser(seed: int = 0) -> Chooser:
    """LLM-only baseline with several alternatives: no critic, so each is equally likely."""
    generator = torch.Generator().manual_seed(seed)

    def choose(primitive: int, env_idx: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        return torch.randint(goals.shape[1], (len(env_idx),), generator=generator).to(goals.device)

    return choose


class PlanExecutor:
    """Batched state machine over a validated :class:`Plan`."""

    def __init__(
        self,
        plan: Plan,
        adapter: TaskAdapter,
        mapping: EEDeltaPoseMapping,
        num_envs: int,
        config: ExecutorConfig | None = None,
        chooser: Chooser = first_alternative,
        device: torch.device | str = "cpu",
    ):
        self.plan = plan
        self.adapter = adapter
        self.mapping = mapping
        self.config = config or ExecutorConfig()
        self.chooser = chooser
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.num_primitives = len(plan.primitives)
        self.num_alternatives = [len(p.alternatives) for p in plan.primitives]
        n, d = num_envs, self.device
        self.primitive = torch.zeros(n, dtype=torch.long, device=d)
        self.phase = torch.zeros(n, dtype=torch.long, device=d)
        self.phase_steps = torch.zeros(n, dtype=torch.long, device=d)
        self.chosen = torch.zeros(n, self.num_primitives, dtype=torch.long, device=d)
        self.goal = torch.zeros(n, 7, device=d)  # EE goal of the current primitive
        self.object_goal = torch.zeros(n, 7, device=d)  # transport: goal pose of the held object
        self.grasp_start = torch.zeros(n, 7, device=d)  # transport: object in TCP frame at start
        self.approach = torch.zeros(n, 3, device=d)  # unit direction of the final approach
        self.object_start = torch.zeros(n, 3, device=d)
        self.previous_object = torch.zeros(n, 3, device=d)
        self.target = torch.zeros(n, 7, device=d)  # intermediate target of the current phase
        self.gripper_goal = torch.full((n,), GRIPPER_OPEN, device=d)
        #: (N,) True where the last action was a guarded (slow, precise) approach.
        self.guarded = torch.zeros(n, dtype=torch.bool, device=d)
        self._distance_table, self._gripper_table = self._phase_targets()
        #: Number of times primitive j has started in any env (for logging).
        self.starts = torch.zeros(self.num_primitives, dtype=torch.long)

    # ------------------------------------------------------------------ public API
    @property
    def finished(self) -> torch.Tensor:
        """(N,) True where every primitive has completed."""
        return self.primitive >= self.num_primitives

    def reset(self, state: TaskState, mask: torch.Tensor | None = None) -> None:
        """Start the plan from its first primitive in the envs of ``mask`` (all when None)."""
        mask = (
            torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
            if mask is None
            else mask
        )
        idx = mask.nonzero().reshape(-1)
        if len(idx) == 0:
            return
        self.primitive[idx] = 0
        self.chosen[idx] = 0
        self._start_primitive(idx, state)
        self._refresh_targets()

    def act(self, state: TaskState) -> torch.Tensor:
        """Advance every env's state machine on ``state`` and return base actions (N, 7)."""
        self._track_held_objects(state)
        self._refresh_targets()
        if self._advance(state):
            self._refresh_targets()
        speed, self.guarded = self._speed_limits()
        axis = torch.where(
            self.guarded.unsqueeze(-1), self.approach, torch.zeros_like(self.approach)
        )
        action = pd_action(
            self.mapping,
            self.config.gains,
            state.tcp_pose,
            self.target,
            self.gripper_goal,
            speed,
            approach_axis=axis,
        )
        self.phase_steps += 1
        return action

    def state_dict(self) -> dict[str, torch.Tensor]:
        names = (
            "primitive",
            "phase",
            "phase_steps",
            "chosen",
            "goal",
            "object_goal",
            "grasp_start",
        )
        names += ("approach",)
        names += ("object_start", "previous_object", "target", "gripper_goal", "starts")
        return {k: getattr(self, k).clone() for k in names}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        for key, value in state.items():
            getattr(self, key).copy_(value)

    # ------------------------------------------------------------------ internals
    def _object_positions(self, state: TaskState) -> torch.Tensor:
        """Position (N, 3) of the object the current primitive manipulates (last one when done)."""
        out = torch.zeros(self.num_envs, 3, device=self.device)
        current = self.primitive.clamp(max=self.num_primitives - 1)
        for j, step in enumerate(self.plan.primitives):
            mask = current == j
            if mask.any():
                out[mask] = state.object_pose(step.object)[mask, :3].to(self.device)
        return out

    def _start_primitive(self, idx: torch.Tensor, state: TaskState) -> None:
        """Parse the alternatives of each env's current primitive, choose one, set goals."""
        for j, step in enumerate(self.plan.primitives):
            sub = idx[self.primitive[idx] == j]
            if len(sub) == 0:
                continue
            self.starts[j] += len(sub)
            part = state.index(sub.to(state.tcp_pose.device))
            frames = self.adapter.frames(part)
            tcp = part.tcp_pose.to(self.device)
            if isinstance(step, PickStep):
                goals = torch.stack(
                    [pick_goal(a.spec, frames, tcp) for a in step.alternatives], dim=1
                )
                choice = self.chooser(j, sub, goals).to(self.device)
                rows = torch.arange(len(sub), device=self.device)
                self.goal[sub] = goals[rows, choice]
                # The gripper's z-axis points through the fingers: the direction of approach.
                z = torch.tensor([0.0, 0.0, 1.0], device=self.device).expand(len(sub), 3)
                self.approach[sub] = quat_apply(self.goal[sub, 3:7], z)
                self.object_start[sub] = part.object_pose(step.object)[:, :3].to(self.device)
            else:
                grasp = grasp_offset(tcp, part.object_pose(step.object).to(self.device))
                parsed = [transport_goal(a.spec, frames, grasp) for a in step.alternatives]
                goals = torch.stack([p.ee_pose for p in parsed], dim=1)
                choice = self.chooser(j, sub, goals).to(self.device)
                rows = torch.arange(len(sub), device=self.device)
                self.goal[sub] = goals[rows, choice]
                self.grasp_start[sub] = grasp
                self.object_goal[sub] = torch.stack([p.object_pose for p in parsed], 1)[
                    rows, choice
                ]
                self.approach[sub] = torch.stack([p.approach_direction for p in parsed], 1)[
                    rows, choice
                ]
            self.chosen[sub, j] = choice
        self.phase[idx] = Phase.PRE
        self.phase_steps[idx] = 0
        self.previous_object[idx] = self._object_positions(state)[idx]

    def _track_held_objects(self, state: TaskState) -> None:
        """Re-aim each moving transport's EE goal at its object goal through the grasp as it is now.

        The goal of the held object is fixed when the transport starts, but the object turns and
        slides in the fingers (a peg held near one end sags under gravity, contact pushes it);
        composing the object goal with the current grasp offset every step closes that loop. Once
        per step, before the phase logic: a transport that starts in this step gets the same goal
        from :meth:`_start_primitive`, which measures the grasp on the same state.
        """
        cfg = self.config
        moving = (self.phase == Phase.PRE) | (self.phase == Phase.APPROACH)
        holding = state.gripper_opening.to(self.device) > cfg.empty_grip_opening
        for j, step in enumerate(self.plan.primitives):
            if not isinstance(step, TransportStep):
                continue
            idx = ((self.primitive == j) & moving & holding).nonzero().reshape(-1)
            if len(idx) == 0:
                continue
            on_state = idx.to(state.tcp_pose.device)
            tcp = state.tcp_pose[on_state].to(self.device)
            grasp = grasp_offset(tcp, state.object_pose(step.object)[on_state].to(self.device))
            start = self.grasp_start[idx]
            drift = (grasp[:, :3] - start[:, :3]).norm(dim=-1)
            turn = quat_angle_between(grasp[:, 3:7], start[:, 3:7])
            firm = (drift < cfg.max_grasp_drift) & (turn < cfg.max_grasp_turn)
            self.goal[idx[firm]] = pose_compose(
                self.object_goal[idx[firm]], pose_inverse(grasp[firm])
            )

    def _phase_targets(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(P, 4) offset back along the approach axis and (P, 4) gripper command, per primitive
        and phase: the whole phase logic of the targets, as tables indexed by env."""
        cfg = self.config
        distance = torch.zeros(self.num_primitives, len(Phase))
        gripper = torch.zeros(self.num_primitives, len(Phase))
        for j, step in enumerate(self.plan.primitives):
            if isinstance(step, PickStep):
                table = {
                    Phase.PRE: (cfg.pre_grasp_distance, GRIPPER_OPEN),
                    Phase.APPROACH: (0.0, GRIPPER_OPEN),
                    Phase.GRIP: (0.0, GRIPPER_CLOSED),
                    Phase.LIFT: (cfg.lift_distance, GRIPPER_CLOSED),
                }
            else:
                pre = {
                    TransportMode.INSERT: cfg.pre_insert_distance,
                    TransportMode.PLACE: cfg.pre_place_distance,
                    TransportMode.DEFAULT: 0.0,
                }[step.mode]
                table = {
                    Phase.PRE: (pre, GRIPPER_CLOSED),
                    Phase.APPROACH: (0.0, GRIPPER_CLOSED),
                    Phase.GRIP: (0.0, GRIPPER_OPEN),
                    Phase.LIFT: (cfg.retreat_distance, GRIPPER_OPEN),
                }
            for phase, (d, g) in table.items():
                distance[j, phase], gripper[j, phase] = d, g
        return distance.to(self.device), gripper.to(self.device)

    def _refresh_targets(self) -> None:
        """Intermediate target pose and gripper command of every env's current phase (envs past
        the last primitive keep theirs)."""
        active = ~self.finished
        j = self.primitive.clamp(max=self.num_primitives - 1)
        distance = self._distance_table[j, self.phase].unsqueeze(-1)
        target = self.goal.clone()
        target[:, :3] -= self.approach * distance
        self.target = torch.where(active.unsqueeze(-1), target, self.target)
        gripper = self._gripper_table[j, self.phase]
        self.gripper_goal = torch.where(active, gripper, self.gripper_goal)

    def _speed_limits(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Speed limit (N,) of each env's phase, and (N,) True where it is a guarded approach."""
        gains = self.config.gains
        approach = (self.phase == Phase.APPROACH) & ~self.finished
        fine = approach & self._primitive_is(
            lambda s: isinstance(s, PickStep) or s.mode == TransportMode.PLACE
        )
        insert = approach & self._primitive_is(
            lambda s: isinstance(s, TransportStep) and s.mode == TransportMode.INSERT
        )
        speed = torch.where(fine, gains.fine_speed, gains.max_speed)
        return torch.where(insert, gains.insert_speed, speed), fine | insert

    def _primitive_is(self, predicate: Callable[[PickStep | TransportStep], bool]) -> torch.Tensor:
        out = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        for j, step in enumerate(self.plan.primitives):
            if predicate(step):
                out |= self.primitive == j
        return out

    def _advance(self, state: TaskState) -> bool:
        """Phase transitions on the current state; starts the next primitive where one ended.

        Returns whether any env changed phase or primitive (its targets need refreshing)."""
        cfg = self.config
        tcp = state.tcp_pose.to(self.device)
        pos_err, rot_err = pose_error(tcp, self.target)
        dist, angle = pos_err.norm(dim=-1), rot_err.norm(dim=-1)
        reached = (dist < cfg.reach_tolerance) & (angle < cfg.rotation_tolerance)
        reached_pre = (dist < cfg.reach_tolerance) & (angle < cfg.pre_rotation_tolerance)
        reached_fine = (dist < cfg.fine_tolerance) & (angle < cfg.rotation_tolerance)
        aligned = (dist < cfg.insert_tolerance) & (angle < cfg.insert_rotation_tolerance)
        objects = self._object_positions(state)
        static = (objects - self.previous_object).norm(dim=-1) < cfg.static_tolerance
        opening = state.gripper_opening.to(self.device)
        steps = self.phase_steps
        new_phase = self.phase.clone()
        done = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        for j, step in enumerate(self.plan.primitives):
            here = self.primitive == j
            if not here.any():
                continue
            pre, approach = here & (self.phase == Phase.PRE), here & (self.phase == Phase.APPROACH)
            grip, lift = here & (self.phase == Phase.GRIP), here & (self.phase == Phase.LIFT)
            if isinstance(step, PickStep):
                new_phase[pre & reached_pre] = Phase.APPROACH
                new_phase[approach & reached_fine] = Phase.GRIP
                new_phase[grip & (steps >= cfg.grip_steps)] = Phase.LIFT
                lifted = ((objects - self.object_start) * -self.approach).sum(
                    -1
                ) > cfg.pick_done_lift
                done |= lift & lifted
                new_phase[lift & ~lifted & (opening < cfg.empty_grip_opening)] = Phase.PRE  # missed
            elif step.mode == TransportMode.DEFAULT:
                done |= (pre | approach) & reached & static
            else:
                if step.mode == TransportMode.INSERT:
                    # Insertion needs the axes aligned before entering: no early start here.
                    new_phase[pre & aligned] = Phase.APPROACH
                    done |= approach & reached_fine
                else:
                    new_phase[pre & reached_pre] = Phase.APPROACH
                    new_phase[approach & reached_fine] = Phase.GRIP
                    new_phase[grip & (steps >= cfg.release_steps)] = Phase.LIFT
                    done |= lift & reached
        changed = new_phase != self.phase
        self.phase = new_phase
        self.phase_steps[changed] = 0
        finished_last = done & (self.primitive == self.num_primitives - 1)
        # Finishing the last primitive: keep holding its final target (phase unchanged).
        self.primitive[finished_last] = self.num_primitives
        advance = done & ~finished_last
        # Where the object is now, for the next step's "static" test; a primitive that starts
        # here measures its own object in _start_primitive.
        self.previous_object = torch.where(advance.unsqueeze(-1), self.previous_object, objects)
        if advance.any():
            self.primitive[advance] += 1
            self._start_primitive(advance.nonzero().reshape(-1), state)
        return bool((changed | done).any())
