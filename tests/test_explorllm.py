"""ExploRLLM above the simulator: layout, crops, hybrid SAC, code policies, training and the CLI."""

from __future__ import annotations

import json
import signal
from collections.abc import Callable

import numpy as np
import pytest
import torch

from cli_helpers import error_lines, run_lgrl, signal_once_training
from lgrl.explorllm.agent import HybridSACAgent, HybridSACConfig
from lgrl.explorllm.code_policy import (
    SHIPPED_HIGH_LEVEL,
    SHIPPED_LOW_LEVEL,
    CodePolicy,
    CodePolicyError,
    best_candidate,
    provenance,
    shipped_source,
)
from lgrl.explorllm.layout import ObjectLayout, ObjectObservation
from lgrl.explorllm.observe import Perceived
from lgrl.explorllm.perception import NoisyGroundTruthDetector, crop_around, pixel_to_residual

LAYOUT = ObjectLayout(max_objects=4, crop_pixels=8)


def _observation(
    batch: int, target: torch.Tensor, destination: torch.Tensor | int = 3
) -> ObjectObservation:
    """Random crops and positions; "put slot ``target`` into slot ``destination``"."""
    m = LAYOUT.max_objects
    command = torch.zeros(batch, m, m)
    command[torch.arange(batch), target, destination] = 1.0
    valid = torch.tensor([True, True, True, False]).expand(batch, m)
    return ObjectObservation(
        torch.rand(batch, m, 4, 8, 8), torch.rand(batch, m, 2), torch.zeros(batch, m, 2),
        command, valid, torch.zeros(batch, 1), torch.zeros(batch, m),
    )  # fmt: skip


def _train_bandit(
    make: Callable[[int], tuple[ObjectObservation, torch.Tensor]],
    reward_of: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor],
    steps: int = 400,
) -> HybridSACAgent:
    """A hybrid SAC agent trained on one-step episodes: ``make(batch)`` gives observations and
    each one's rewarded slot, ``reward_of(slot, discrete, residual)`` the reward."""
    torch.manual_seed(0)
    cfg = HybridSACConfig(learning_starts=64, batch_size=32, lr=1e-3)
    agent = HybridSACAgent(LAYOUT, cfg, seed=0)
    for _ in range(steps):
        observation, slot = make(8)
        obs = LAYOUT.pack(observation)
        discrete, residual = agent.act(obs)
        reward = reward_of(slot, discrete, residual)
        agent.observe(obs, discrete, residual, reward, obs, torch.ones(8, dtype=torch.bool))
        if agent.ready_to_update():
            agent.update()
    return agent


def test_layout_round_trip() -> None:
    obs = _observation(5, torch.tensor([0, 1, 2, 0, 1]))
    back = LAYOUT.unpack(LAYOUT.pack(obs))
    assert LAYOUT.pack(obs).shape == (5, LAYOUT.obs_dim)
    for a, b in zip(obs, back, strict=True):
        assert torch.equal(a.float(), b.float())
    primitive, slot = LAYOUT.split_action(torch.tensor([0, 3, 4, 7]))
    assert primitive.tolist() == [0, 0, 1, 1] and slot.tolist() == [0, 3, 0, 3]


def test_crops_are_world_aligned_whatever_the_camera() -> None:
    """A bright pixel 2 cm right (+x) of a detection lands right of the crop's centre, for a
    camera whose image is mirrored and scaled (v grows towards -y)."""
    image = torch.zeros(1, 4, 64, 64)

    def world_to_pixel(xy: torch.Tensor) -> torch.Tensor:
        return torch.stack([32 + 100 * xy[..., 0], 32 - 100 * xy[..., 1]], dim=-1)

    u, v = world_to_pixel(torch.tensor([0.12, 0.10]))  # the point (0.12, 0.10)
    image[0, :, int(v), int(u)] = 1.0
    crops = crop_around(image, torch.tensor([[[0.10, 0.10]]]), 0.04, 16, world_to_pixel)
    heat = crops[0, 0, 0]
    row, col = divmod(int(heat.argmax()), 16)
    residual = pixel_to_residual(torch.tensor([col, row], dtype=torch.float32), 16)
    assert residual[0] * 0.04 == pytest.approx(0.02, abs=0.004)
    assert residual[1] * 0.04 == pytest.approx(0.0, abs=0.004)


def test_detector_noise_has_the_stated_scale() -> None:
    truth = torch.zeros(1, 4000, 2)
    detected = NoisyGroundTruthDetector(0.025).detect(truth, torch.Generator().manual_seed(0))
    assert float(detected.std()) == pytest.approx(0.025, rel=0.05)
    with pytest.raises(ValueError, match="noise"):
        NoisyGroundTruthDetector(-1.0)


def test_hybrid_sac_learns_which_object_and_which_residual() -> None:
    """One-step bandit: reward for picking the slot the command names, more for a residual
    near (0.5, 0.5). SAC must get both the discrete and the continuous part right."""

    def make(batch: int) -> tuple[ObjectObservation, torch.Tensor]:
        target = torch.randint(0, 3, (batch,))
        return _observation(batch, target), target

    def reward_of(target: torch.Tensor, discrete: torch.Tensor, residual: torch.Tensor):
        primitive, slot = LAYOUT.split_action(discrete)
        hit = (primitive == 0) & (slot == target)
        return hit.float() * (1 - (residual - 0.5).abs().sum(-1)).clamp(min=0)

    agent = _train_bandit(make, reward_of)
    target = torch.randint(0, 3, (200,))
    discrete, residual = agent.act(LAYOUT.pack(_observation(200, target)), deterministic=True)
    primitive, slot = LAYOUT.split_action(discrete)
    assert float(((primitive == 0) & (slot == target)).float().mean()) > 0.9
    assert (residual.mean(0) - 0.5).abs().max() < 0.2
    assert not bool(torch.isinf(discrete.float()).any())
    # Padding slots are never chosen.
    assert bool((slot != 3).all())


def test_hybrid_sac_learns_to_place_on_the_slot_the_command_puts_something_into() -> None:
    """One-step bandit: slot 0 goes into slot 1 or 2 (random); placing on that destination pays.
    The destination's own token must know that the command names it: attention is blind to slot
    order, so without each token's index and the command's column this stays at chance (0.5)."""

    def make(batch: int) -> tuple[ObjectObservation, torch.Tensor]:
        destination = torch.randint(1, 3, (batch,))
        return _observation(batch, torch.zeros(batch, dtype=torch.long), destination), destination

    def reward_of(destination: torch.Tensor, discrete: torch.Tensor, residual: torch.Tensor):
        primitive, slot = LAYOUT.split_action(discrete)
        return ((primitive == 1) & (slot == destination)).float()

    agent = _train_bandit(make, reward_of)
    observation, destination = make(200)
    primitive, slot = LAYOUT.split_action(agent.act(LAYOUT.pack(observation), True)[0])
    assert float(((primitive == 1) & (slot == destination)).float().mean()) > 0.9


def test_hybrid_sac_checkpoint_round_trip() -> None:
    agent = HybridSACAgent(LAYOUT, HybridSACConfig(), seed=3)
    other = HybridSACAgent(LAYOUT, HybridSACConfig(), seed=4)
    other.load_state_dict(agent.state_dict())
    obs = LAYOUT.pack(_observation(4, torch.tensor([0, 1, 2, 0])))
    assert all(
        torch.equal(a, b) for a, b in zip(agent.act(obs, True), other.act(obs, True), strict=True)
    )


def _perceived() -> Perceived:
    """Three letters and three bowls; letter 1 goes into bowl 2 (slot 5)."""
    crops = torch.zeros(1, 6, 4, 16, 16)
    crops[0, 1, 3, 2:5, 10:13] = 0.01  # solid letter material up and right of centre
    command = torch.full((1, 6), -1, dtype=torch.long)
    command[0, 1] = 5
    detected = torch.tensor(
        [[[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0, 0.1], [0.1, 0.1], [0.2, 0.1]]]
    )
    return Perceived(
        flat=torch.zeros(1, 1), detected=detected, crops=crops,
        holding=torch.tensor([False]), held=torch.tensor([-1]), command=command,
    )  # fmt: skip


def test_shipped_code_policy_picks_the_commanded_letter_on_its_material() -> None:
    for name in (SHIPPED_HIGH_LEVEL, *SHIPPED_LOW_LEVEL):
        assert "AUTHORED REFERENCE" in provenance(shipped_source(name)), name
    with CodePolicy.shipped(num_letters=3, bowl_radius=0.06) as policy:
        step = policy.act(_perceived())
        assert not bool(step.errors.any()), policy.failures
        assert int(step.discrete) == 1  # pick (0) * 6 + slot 1
        assert float(step.residual[0, 0]) > 0.1 and float(step.residual[0, 1]) < -0.1
        holding = _perceived()
        holding.holding[0], holding.held[0] = True, 1
        assert int(policy.act(holding).discrete) == 6 + 5  # place into bowl 2 (slot 5)


@pytest.mark.parametrize(
    "high, fragment",
    [
        ("def choose_action(state):\n    return 0, 7\n", "out of range"),
        ("def choose_action(state):\n    return 'pick'\n", "not (primitive, index)"),
        ("def choose_action(state):\n    return 0, float('inf')\n", "give two whole numbers"),
        ("def choose_action(state):\n    return 0.5, 0.5\n", "give two whole numbers"),
        ("def choose_action(state):\n    return True, '0'\n", "give two whole numbers"),
        ("def choose_action(state):\n    while True:\n        pass\n", "CPU"),
    ],
)
def test_bad_code_answers_are_errors_not_actions(high: str, fragment: str) -> None:
    with CodePolicy(high, shipped_source(SHIPPED_LOW_LEVEL[0]), 3, 0.06) as policy:
        # A wide wall-clock margin: on loaded cores the CPU limit must still be the one that reports.
        policy.high.limits = type(policy.high.limits)(cpu_seconds=0.5, call_timeout_s=60.0)
        step = policy.act(_perceived())
        assert bool(step.errors.all())
        assert fragment in policy.failures[-1]


@pytest.mark.parametrize(
    "heat, fragment",
    [
        ("np.full(crop.shape[1:], np.nan)", "NaN or infinite values"),
        ("-np.ones(crop.shape[1:])", "negative values"),
        ("np.ones((3, 3))", "returned shape (3, 3), not ("),
        ("np.zeros(crop.shape[1:])", "all-zero"),
        ("'hot'", "not numbers"),
    ],
)
def test_bad_heat_maps_are_errors_not_actions(heat: str, fragment: str) -> None:
    low = f"import numpy as np\n\ndef affordance(crop, primitive):\n    return {heat}\n"
    with CodePolicy(shipped_source(SHIPPED_HIGH_LEVEL), low, 3, 0.06) as policy:
        step = policy.act(_perceived())
        assert bool(step.errors.all())
        assert fragment in policy.failures[-1]


def test_a_heat_map_of_huge_finite_values_is_a_distribution_like_any_other() -> None:
    """Their sum overflows to inf; scaled to a maximum of 1 first, they are uniform weights."""
    low = "import numpy as np\n\ndef affordance(crop, primitive):\n"
    low += "    return np.full(crop.shape[1:], 1e308)\n"
    with CodePolicy(shipped_source(SHIPPED_HIGH_LEVEL), low, 3, 0.06) as policy:
        step = policy.act(_perceived())
        assert not bool(step.errors.any()), policy.failures
        assert bool(step.residual.abs().le(1.0).all())


def test_refused_code_fails_with_one_line_and_scores_minus_infinity() -> None:
    with pytest.raises(CodePolicyError, match="import of 'os'"):
        CodePolicy("import os\ndef choose_action(state):\n    return 0, 0\n", "", 3, 0.06)

    def score(source: str) -> float:
        if "bad" in source:
            raise CodePolicyError("refused")
        return float(len(source))

    best, scores = best_candidate(["ab", "bad", "abc"], score)
    assert best == 2 and scores[1] == float("-inf")


def test_sandboxed_numpy_reductions_work() -> None:
    """ndarray reductions import numpy internals lazily; the sandbox must not refuse them."""
    from lgrl.sandbox import SandboxedFunction

    source = (
        "def f(a):\n    b = a > 0\n    return [float(a.sum()), float(b.sum()), float(a.std())]\n"
    )
    with SandboxedFunction(source, "f") as fn:
        assert fn(a=np.arange(4.0)) == [6.0, 3.0, pytest.approx(np.arange(4.0).std())]


def test_cli_refuses_mismatched_method_and_task_in_one_line() -> None:
    for args, fragment in (
        (("train", "PickCube-v1", "--method", "explorllm"), "runs on PlaceLetterInBowl-v1"),
        (("train", "PlaceLetterInBowl-v1"), "--method explorllm"),
        (("train", "PickCube-v1", "--epsilon", "0.5"), "--epsilon goes with"),
        (("train", "PlaceLetterInBowl-v1", "--method", "explorllm", "--epsilon", "2"), "[0, 1]"),
        (("eval", "PickCube-v1", "--policy", "base", "--layout", "AO"), "--layout"),
        (("eval", "PlaceLetterInBowl-v1", "--policy", "base"), "--policy code"),
        (("eval", "LettersToBowls-v1", "--policy", "code", "--plan", "p.json"), "--plan goes"),
        (("eval", "LettersToBowls-v1", "--policy", "no/such/run"), "no/such/run"),
        # --steps is the total, as for every method: 300 cannot hold the 20000-step warm-up.
        (("train", "PlaceLetterInBowl-v1", "--method", "explorllm", "--steps", "300"), "warm-up"),
    ):
        proc = run_lgrl(*args, timeout=120)
        lines = error_lines(proc)
        assert proc.returncode == 2, (args, proc.stderr)
        assert len(lines) == 1 and fragment in lines[0], (args, lines)


@pytest.mark.sim
def test_train_resume_and_eval_a_tiny_run(tmp_path) -> None:
    out = tmp_path / "run"
    common = ("--method", "explorllm", "--candidate-episodes", "1", "--final-eval-episodes", "2")
    proc = run_lgrl(
        "train", "PlaceLetterInBowl-v1", *common, "--steps", "10", "--warmup-steps", "4",
        "--eval-every", "5", "--learning-starts", "4", "--out", str(out), "--json",
        timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["steps"] == 10 and 0.0 <= result["success_rate"] <= 1.0
    assert result["resumed_at"] is None
    assert "sapien_cuda" not in proc.stderr  # ManiSkill's log as every lgrl env shows it
    assert result["code_candidates"]["chosen"] in SHIPPED_LOW_LEVEL
    assert "heldout" in result and result["code_policy"]["episodes"] == 2
    assert (out / "plots" / "success.png").exists() and (out / "checkpoints" / "last.pt").exists()
    rows = (out / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("step,success_rate,low_level_error_rate")
    assert [r.split(",")[0] for r in rows[1:]] == ["0", "5", "10"]
    assert "train_return" in rows[0] and "train_return_mean" in result
    assert any((out / "tb").iterdir())  # the same run-directory layout as every method
    # A run is never overwritten: training into it again without --resume is refused.
    again = run_lgrl(
        "train", "PlaceLetterInBowl-v1", *common, "--steps", "10", "--warmup-steps", "4",
        "--out", str(out), timeout=600,
    )  # fmt: skip
    assert again.returncode == 2 and "already holds a run" in again.stderr
    proc = run_lgrl(
        "train", "PlaceLetterInBowl-v1", "--method", "explorllm", "--resume", "--steps", "12",
        "--out", str(out), "--json", timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    resumed = json.loads(proc.stdout.strip().splitlines()[-1])
    assert resumed["steps"] == 12 and resumed["resumed_at"] == 10
    starts = json.loads((out / "provenance.json").read_text())
    assert [s["resume"] for s in starts] == [False, True]  # one record per start, each whole
    assert starts[1]["resumed_from_step"] == 10 and starts[1]["experience_restored"] is False
    proc = run_lgrl(
        "eval", "PlaceLetterInBowl-v1", "--policy", str(out), "--episodes", "2", "--json",
        "--split", "heldout", timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["split"] == "heldout" and summary["episodes"] == 2


@pytest.mark.sim
def test_sigterm_checkpoints_at_the_step_reached_and_the_resume_goes_on(tmp_path) -> None:
    out = tmp_path / "run"
    common = ["--method", "explorllm", "--candidate-episodes", "1", "--final-eval-episodes", "1"]
    args = ["train", "PlaceLetterInBowl-v1", *common, "--steps", "100000", "--warmup-steps", "0"]
    args += ["--eval-every", "100000", "--learning-starts", "4", "--out", str(out)]
    code, err = signal_once_training(args, out / "metrics.csv", signal.SIGTERM, after_s=5)
    assert code == 128 + signal.SIGTERM, err[-2000:]
    stopped_at = int(torch.load(out / "checkpoints" / "last.pt", weights_only=False)["step"])
    assert stopped_at > 0
    assert f"stopped by SIGTERM at env step {stopped_at}" in err.strip().splitlines()[-1]
    proc = run_lgrl(
        "train", "PlaceLetterInBowl-v1", "--method", "explorllm", "--resume", "--steps",
        str(stopped_at + 2), "--out", str(out), "--json", timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    resumed = json.loads(proc.stdout.strip().splitlines()[-1])
    assert resumed["resumed_at"] == stopped_at and resumed["steps"] == stopped_at + 2


@pytest.mark.sim
@pytest.mark.parametrize("task", ["PlaceLetterInBowl-v1", "LettersToBowls-v1"])
def test_the_read_instruction_matches_the_task_and_crops_hold_their_objects(task: str) -> None:
    from lgrl.explorllm.observe import ObservationBuilder
    from lgrl.explorllm.train import make_tabletop

    env = make_tabletop(task, "NO", "heldout")
    try:
        builder = ObservationBuilder(env.unwrapped, seed=0)
        for seed in range(3):
            obs, _ = env.reset(seed=seed)
            command = env.unwrapped.command()[0]
            expected = torch.full((6,), -1)
            if task == "PlaceLetterInBowl-v1":
                expected[command[0]] = 3 + command[1]
            else:
                expected[:3] = 3 + command
            perceived = builder.perceive(obs)
            assert torch.equal(perceived.command[0], expected)
            # Every letter crop sees letter material (~1 cm), every bowl crop a wall (3.5 cm).
            heights = perceived.crops[0, :, 3].amax(dim=(1, 2))
            assert bool((heights[:3] > 0.008).all()) and bool((heights[3:] > 0.03).all())
            assert perceived.flat.shape == (1, builder.layout.obs_dim)
    finally:
        env.close()


@pytest.mark.sim
@pytest.mark.parametrize(("task", "moves"), [("PlaceLetterInBowl-v1", 1), ("LettersToBowls-v1", 3)])
def test_the_open_loop_code_policy_calls_one_pick_and_one_place_per_move(
    task: str, moves: int
) -> None:
    """'cap' runs the code as a CaP program: it never retries, so it never takes more than two
    primitives per commanded move, and it cannot beat the closed-loop code on the same episodes."""
    from lgrl.explorllm.train import evaluate_policy

    cap = evaluate_policy(task, "cap", episodes=6, seed=0)
    closed = evaluate_policy(task, "code", episodes=6, seed=0)
    assert cap["mean_steps"] <= 2 * moves
    assert cap["success_rate"] <= closed["success_rate"]
    assert cap["picks"] <= moves * cap["episodes"]


@pytest.mark.sim
def test_a_missing_code_policy_file_is_refused_before_the_run_folder_is_written(tmp_path) -> None:
    from lgrl.explorllm.code_policy import CodePolicyError
    from lgrl.explorllm.train import ExplorllmConfig, ExplorllmTrainer

    missing = tmp_path / "missing_low_level.py"
    cfg = ExplorllmConfig(
        task="PlaceLetterInBowl-v1", steps=2, eval_episodes=1, candidate_episodes=1,
        low_level=[str(missing)],
    )  # fmt: skip
    with pytest.raises(CodePolicyError, match="missing_low_level.py"):
        ExplorllmTrainer(cfg, tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.sim
def test_evaluation_leaves_the_training_env_alone(tmp_path) -> None:
    """An evaluation on the training env would end the episode in flight (issue 20, bug 1)."""
    from lgrl.explorllm.train import ExplorllmConfig, ExplorllmTrainer

    cfg = ExplorllmConfig(
        task="PlaceLetterInBowl-v1", steps=2, warmup_steps=0, eval_episodes=1,
        candidate_episodes=1,
    )  # fmt: skip
    trainer = ExplorllmTrainer(cfg, tmp_path / "run")
    try:

        def refuse(*args: object, **kwargs: object) -> None:
            raise AssertionError("evaluation stepped the training env")

        trainer.env.step = refuse  # type: ignore[method-assign]
        trainer.env.reset = refuse  # type: ignore[method-assign]
        assert 0.0 <= trainer.evaluate().success_rate <= 1.0
    finally:
        trainer.close()
