"""The residual environment: the agent acts on top of the plan-driven base policy.

Action: the agent's residual a_re ∈ [-1, 1]^7 on top of the plan's base policy
(:class:`PlanExecutor`), in one of two modes (:mod:`lgrl.residual.config`). ``goal``: a_re's arm
part moves the target the PD controller tracks (:func:`goal_correction`, up to the configured
reach), and the base policy's action towards the moved target is applied. ``action``: a = clip(a_p
+ λ · a_re, -1, 1) (λ = ``residual_scale``, shrunk where the base policy needs precision). In both
the gripper is the base policy's but where the phase lets the policy release. Observation: the task's state observation, the current
primitive's goal g (7), one-hot primitive index (P + 1, the last meaning "plan finished"), one-hot
phase (4) and the gripper goal (1). Reward: the intrinsic reward of the current primitive plus the
success bonus (see :mod:`lgrl.residual.rewards`).

The wrapper has the :class:`BatchedEnv` interface (``reset`` / ``step`` returning a
:class:`StepResult`, same auto-reset semantics) so evaluation code serves both. When a primitive
starts in some envs, the affordance chooser scores each alternative with ``value_fn`` on the
observation that alternative's goal would give (eq. 6/7) and asks the selector to pick.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import torch

from lgrl.envs.batched import BatchedEnv, EnvWrapper, StepResult
from lgrl.envs.state import TaskState
from lgrl.planning.plan import Plan
from lgrl.primitives.base import Phase
from lgrl.primitives.executor import PlanExecutor
from lgrl.residual.config import ResidualConfig
from lgrl.residual.draws import BalancedDraws
from lgrl.residual.rewards import success_bonus, velocity_penalty
from lgrl.rl.seeding import derive_seed
from lgrl.robot import PANDA, RobotDescription
from lgrl.selector import AffordanceSelector

ValueFn = Callable[[torch.Tensor], torch.Tensor]
Selection = Literal["train", "evaluate", "uniform"]
NUM_PHASES = len(Phase)


def goal_correction(residual: torch.Tensor, config: ResidualConfig) -> torch.Tensor:
    """(N, 6) target correction of a goal residual (N, 7): its position part times
    ``goal_reach`` (m), its rotation part times ``goal_turn`` (rad, a world-frame rotation
    vector); the gripper entry is not part of it. This is the residual's whole reach: at most
    ``goal_reach`` along each world axis, in every phase."""
    scale = residual.new_tensor([config.goal_reach] * 3 + [config.goal_turn] * 3)
    return residual[:, :6] * scale


def gripper_weights(
    config: ResidualConfig, release: torch.Tensor, robot: RobotDescription = PANDA
) -> torch.Tensor:
    """(N, A) weights of a goal residual on the action: zero on the arm (its arm part moves the
    target instead), ``release_authority`` on the gripper where the phase lets the policy
    release."""
    weights = torch.zeros(len(release), robot.action_dim, device=release.device)
    weights[:, robot.gripper_index] = torch.where(release, config.release_authority, 0.0)
    return weights


def residual_weights(
    config: ResidualConfig,
    target: torch.Tensor,
    tcp_pose: torch.Tensor,
    guarded: torch.Tensor,
    release: torch.Tensor | None = None,
    robot: RobotDescription = PANDA,
) -> torch.Tensor:
    """(N, A) λ per env and action dimension for the next action: full in free motion, small
    where the base is precise. The gripper is the base policy's (its logic is complete) except
    where the phase lets the policy release, where its weight is ``release_authority``: a
    residual that could also loosen a grasp elsewhere would make the release hard to learn."""
    n = len(target)
    if config.precision_radius <= 0:
        fraction = torch.ones(n, device=target.device)
    else:
        distance = (target[:, :3] - tcp_pose[:, :3]).norm(dim=-1)
        fraction = (distance / config.precision_radius).clamp(config.precision_min_fraction, 1.0)
        fraction = torch.where(guarded, config.precision_min_fraction, fraction)
    weights = (config.residual_scale * fraction).unsqueeze(-1).expand(n, robot.action_dim).clone()
    release = torch.zeros(n, dtype=torch.bool, device=target.device) if release is None else release
    g = robot.gripper_index
    weights[:, g] = gripper_weights(config, release, robot)[:, g]
    return weights


class ResidualEnv(EnvWrapper):
    """LGRL's MDP over a batched task env; see the module docstring."""

    def __init__(
        self,
        env: BatchedEnv,
        plan: Plan,
        config: ResidualConfig | None = None,
        selector: AffordanceSelector | None = None,
        value_fn: ValueFn | None = None,
        selection: Selection = "train",
        seed: int = 0,
    ):
        super().__init__(env)
        self.plan = plan
        self.config = config or env.adapter.profile().residual
        self.selector = selector or AffordanceSelector(
            [len(p.alternatives) for p in plan.primitives], seed=seed
        )
        #: Critic used to score alternatives; None (e.g. the LLM-only policy) means all score 0.
        self.value_fn = value_fn
        #: primitive index -> alternative index it always takes, bypassing the selector (to
        #: evaluate one affordance of the LLM-only policy on its own).
        self.fixed_alternatives: dict[int, int] = {}
        #: How alternatives are chosen: ``train`` samples from the selector (eq. 6-8, updating
        #: its uncertainty scores); ``evaluate`` applies the selector's evaluation rule (uniform
        #: until the critic is trusted, then its argmax among alternatives that succeed in
        #: training, see :meth:`AffordanceSelector.select_for_evaluation`); ``uniform`` draws each
        #: alternative with equal probability (the LLM-only baseline: no critic, no preference),
        #: dealt per episode so that every combination of alternatives is played equally often.
        self.selection: Selection = selection
        # Uniform choices are dealt per episode, balanced over all combinations of alternatives.
        self._draws = BalancedDraws(
            [len(p.alternatives) for p in plan.primitives], derive_seed(seed, "selector")
        )
        #: (N, P) the combination dealt to each env's current episode.
        self._dealt = torch.zeros(env.num_envs, len(plan.primitives), dtype=torch.long)
        self.executor = PlanExecutor(
            plan,
            env.adapter,
            env.num_envs,
            self.config.executor,
            chooser=self._choose,
            device=env.device,
            control_dt=env.control_dt,
        )
        self.num_primitives = len(plan.primitives)
        self.obs_dim = env.obs_dim + 7 + (self.num_primitives + 1) + NUM_PHASES + 1
        self._raw_obs = torch.zeros(env.num_envs, env.obs_dim, device=env.device)
        self._base_action = torch.zeros(env.num_envs, env.action_dim, device=env.device)
        self._residual_weight = torch.full(
            (env.num_envs, 1), self.config.residual_scale, device=env.device
        )
        self._elapsed = torch.zeros(env.num_envs, dtype=torch.long, device=env.device)
        #: Plan features of the observation last returned (what the next action acts on).
        self._plan_features = self._current_features()

    # ----------------------------------------------------------------- observation
    def _features(
        self,
        goal: torch.Tensor,
        primitive: torch.Tensor,
        phase: torch.Tensor,
        gripper: torch.Tensor,
    ) -> torch.Tensor:
        prim = torch.nn.functional.one_hot(primitive, self.num_primitives + 1).to(goal.dtype)
        ph = torch.nn.functional.one_hot(phase.clamp(max=NUM_PHASES - 1), NUM_PHASES).to(goal.dtype)
        return torch.cat([goal, prim, ph, gripper.reshape(-1, 1).to(goal.dtype)], dim=-1)

    def plan_step_of(self, obs: torch.Tensor) -> torch.Tensor:
        """(N,) the plan step each observation's env is in (the number of steps once the plan
        has finished), read off its one-hot part: what an agent's held exploration follows."""
        start = self.inner.obs_dim + 7
        return obs[:, start : start + self.num_primitives + 1].argmax(dim=-1)

    def acting_of(self, obs: torch.Tensor) -> torch.Tensor:
        """(N, A) bool: which residual entries act on the applied action in each observation's
        state. The arm's always; the gripper's only in a phase that lets the policy release,
        read off the observation's step and phase one-hots (the executor's phase table)."""
        start = self.inner.obs_dim + 7
        step = obs[:, start : start + self.num_primitives + 1].argmax(dim=-1)
        phase = obs[
            :, start + self.num_primitives + 1 : start + self.num_primitives + 1 + NUM_PHASES
        ]
        release = self.executor.release_table.to(obs.device)
        running = step < self.num_primitives
        allowed = release[step.clamp(max=self.num_primitives - 1), phase.argmax(dim=-1)] & running
        acting = torch.ones(len(obs), self.action_dim, dtype=torch.bool, device=obs.device)
        acting[:, self.executor.robot.gripper_index] = allowed
        return acting

    def _current_features(self) -> torch.Tensor:
        ex = self.executor
        return self._features(ex.goal, ex.primitive, ex.phase, ex.gripper_goal)

    def _choose(self, primitive: int, env_idx: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        """Score each alternative goal with the critic and let the selector pick (eq. 6–8)."""
        batch, m = goals.shape[0], goals.shape[1]
        if primitive in self.fixed_alternatives:
            fixed = self.fixed_alternatives[primitive]
            return torch.full((batch,), fixed, dtype=torch.long, device=goals.device)
        values = torch.zeros(batch, m, device=goals.device)
        if m > 1 and self.value_fn is not None:
            raw = self._raw_obs[env_idx].repeat_interleave(m, dim=0)
            prim = torch.full((batch * m,), primitive, dtype=torch.long, device=goals.device)
            phase = torch.full_like(prim, int(Phase.PRE))
            gripper = torch.full((batch * m,), self.executor.scoring_gripper(primitive))
            feats = self._features(
                goals.reshape(batch * m, 7), prim, phase, gripper.to(goals.device)
            )
            with torch.no_grad():
                values = self.value_fn(torch.cat([raw, feats], dim=-1)).reshape(batch, m)
        drawn = self._dealt[env_idx.cpu(), primitive].to(goals.device)
        if self.selection == "uniform":
            return drawn
        if self.selection == "evaluate":
            return self.selector.select_for_evaluation(primitive, values, drawn)
        return self.selector.select(primitive, values, training=True)

    def restart_draws(self) -> None:
        """Deal the uniform draws over alternatives afresh: two evaluations from the same reset
        seed then see the same episodes with the same draws (common random numbers), so the
        LLM-only policy and an evaluation that still draws uniformly score alike."""
        self._draws.restart()

    # ----------------------------------------------------------------- env API
    def reset(self, seed: int | None = None) -> tuple[torch.Tensor, TaskState]:
        obs, state = self.inner.reset(seed=seed)
        self._raw_obs = obs
        self._elapsed.zero_()
        self._dealt = self._draws.take(self.num_envs)
        self.executor.reset(state)
        self._base_action = self.executor.act(state)  # a goal residual moves its target later
        self._residual_weight = self._residual_weights(state)
        self._plan_features = self._current_features()
        return torch.cat([obs, self._plan_features], dim=-1), state

    def step(self, action: torch.Tensor) -> StepResult:
        self.step_async(action)
        return self.step_wait()

    def step_async(self, action: torch.Tensor) -> None:
        residual = action.to(self.device).clamp(-1.0, 1.0)
        base = self._base_action
        if self.config.mode == "goal":
            base = self.executor.command(goal_correction(residual, self.config))
        applied = (base + self._residual_weight * residual).clamp(-1.0, 1.0)
        self.executor.note_applied(applied)
        self._features_before = self._plan_features
        self.inner.step_async(applied)

    def step_wait(self) -> StepResult:
        features_before = self._features_before
        acting = self.executor.primitive.clone()
        phase = self.executor.phase.clone()
        chosen = self.executor.chosen.clone()
        out = self.inner.step_wait()
        self._elapsed += 1
        reward = self._reward(out)
        done = out.done
        episode_success = out.episode_success
        self._raw_obs = out.obs
        if done.any():
            ended = done.cpu()
            self._dealt[ended] = self._draws.take(int(ended.sum()))
            self.executor.reset(out.state, done)
            if self.selection == "train":
                # The selector's books are kept here, for every driver: its warm-up count and
                # the outcomes its evaluation rule trusts the critic by.
                self.selector.episodes_finished(int(ended.sum()))
                self.selector.record_outcomes(chosen.cpu()[ended], episode_success[ended])
        self._elapsed[done] = 0
        self._base_action = self.executor.act(out.state)
        self._residual_weight = self._residual_weights(out.state)
        self._plan_features = self._current_features()
        obs = torch.cat([out.obs, self._plan_features], dim=-1)
        final_obs = obs
        if done.any():
            final_obs = obs.clone()
            final_obs[done] = torch.cat([out.final_obs[done], features_before[done]], dim=-1)
        # Per env, about the step just taken: success, the primitive and phase that acted (P =
        # plan finished) and the alternative chosen for every primitive in this episode.
        info = {
            "success": out.final_state.success,
            "primitive": acting,
            "phase": phase,
            "chosen": chosen,
        }
        return StepResult(
            obs,
            reward,
            out.terminated,
            out.truncated,
            out.state,
            final_obs,
            out.final_state,
            episode_success,
            info,
        )

    def _residual_weights(self, state: TaskState) -> torch.Tensor:
        ex = self.executor
        if self.config.mode == "goal":
            return gripper_weights(self.config, ex.policy_release, ex.robot)
        tcp = state.tcp_pose.to(self.device)
        return residual_weights(
            self.config, ex.target, tcp, ex.guarded, ex.policy_release, ex.robot
        )

    def _reward(self, out: StepResult) -> torch.Tensor:
        """Intrinsic reward of the step that was acting, on the state the step reached, plus the
        velocity penalty, the task's external penalties and the success bonus."""
        cfg = self.config.reward
        state = out.final_state
        reward = self.executor.reward(state, cfg)
        reward += velocity_penalty(state["arm_qvel"].to(self.device), cfg)
        reward += self.adapter.external_reward(state).to(self.device)
        remaining = self.max_episode_steps - self._elapsed
        return reward + success_bonus(state.success.to(self.device), remaining, cfg)
