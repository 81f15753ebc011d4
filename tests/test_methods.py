"""``lgrl train --method``: each baseline resolves to its learner's settings, refuses what it
cannot train with, and trains through the same loop as LGRL."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from lgrl.algorithms import ALGORITHMS
from lgrl.errors import InvalidOptionError
from lgrl.train.config import TrainConfig
from lgrl.train.methods import METHODS, RLPD_UTD, Method, get_method, register_method

#: Learner settings that only make sense for a residual over a base policy, with a test that a
#: resolved config has them on: what no baseline may carry.
RESIDUAL_ONLY = {
    "td3 zero-initialised actor": lambda c: c.td3.zero_init_actor,
    "td3 residual penalty": lambda c: c.td3.residual_penalty != 0,
    "td3 actor warm-up": lambda c: c.td3.actor_warmup_updates != 0,
    "td3 scale-free actor loss": lambda c: c.td3.scale_free_actor_loss,
    "td3 no uniform warm-up": lambda c: not c.td3.uniform_warmup,
    "sac zero-initialised mean": lambda c: c.sac.zero_init_mean,
    "sac actor warm-up": lambda c: c.sac.actor_warmup_updates != 0,
    "sac no uniform warm-up": lambda c: not c.sac.uniform_warmup,
    "ppo residual penalty": lambda c: c.ppo.residual_penalty != 0,
    "ppo value-only warm-up": lambda c: c.ppo.value_warmup_updates != 0,
    "a residual MDP": lambda c: c.residual is not None,
}
BASELINES = [name for name, m in METHODS.items() if not m.residual]


@pytest.mark.parametrize("name", BASELINES)
def test_no_baseline_carries_a_residual_only_setting(name: str) -> None:
    method = get_method(name)
    for algo in method.algos:
        config = TrainConfig(method=name, algo=algo).resolved()  # type: ignore[arg-type]
        carried = [what for what, on in RESIDUAL_ONLY.items() if on(config)]
        assert carried == [], (name, algo)


def test_lgrl_keeps_the_residual_settings() -> None:
    config = TrainConfig(method="lgrl", algo="td3").resolved()
    assert config.td3.zero_init_actor and config.td3.residual_penalty == 1.0
    assert config.residual is not None and not config.td3.uniform_warmup


def test_dense_rewards_train_through_success_and_the_others_end_there() -> None:
    through = {name for name, m in METHODS.items() if m.bootstrap_through_success}
    assert through == {"dense", "text2reward"}


def test_rlpd_backs_up_no_entropy_and_aims_at_half_the_action_entropy() -> None:
    sac = TrainConfig(method="rlpd", algo="sac").resolved().sac
    assert sac.backup_entropy is False and sac.target_entropy == -3.5


def test_changing_one_methods_settings_changes_no_other_methods_config(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def resolved_all() -> dict[tuple[str, str], dict[str, object]]:
        return {
            (name, algo): TrainConfig(method=name, algo=algo).resolved().to_dict()  # type: ignore[arg-type]
            for name, m in METHODS.items()
            for algo in m.algos
        }

    before = resolved_all()
    dense = METHODS["dense"]
    changed = {**dense.settings, "td3": {**dense.settings["td3"], "actor_lr": 1e-5}}
    monkeypatch.setitem(METHODS, "dense", dataclasses.replace(dense, settings=changed))
    after = resolved_all()
    assert after[("dense", "td3")]["td3"]["actor_lr"] == 1e-5  # type: ignore[index]
    assert {k: v for k, v in after.items() if k[0] != "dense"} == {
        k: v for k, v in before.items() if k[0] != "dense"
    }


def test_a_method_name_is_registered_once_unless_replaced_on_purpose() -> None:
    twin = Method("dense", ("sac",), "twin")
    with pytest.raises(InvalidOptionError, match="'dense' is already registered"):
        register_method(twin)
    assert METHODS["dense"] is not twin


def test_every_algorithm_is_registered_with_its_config_and_learning_kind() -> None:
    assert {n: a.off_policy for n, a in ALGORITHMS.items()} == {
        "td3": True,
        "ppo": False,
        "sac": True,
    }
    for name, algorithm in ALGORITHMS.items():
        assert type(getattr(TrainConfig(), name)) is algorithm.config_class


def test_ppo_keeps_the_tasks_reward_tuning() -> None:
    putbox = TrainConfig(task="PutBoxInCupboard-v1", algo="ppo").resolved().residual
    assert putbox is not None
    assert (putbox.reward.success_bonus, putbox.reward.bonus_per_remaining_step) == (500.0, 3.0)
    pick = TrainConfig(task="PickCube-v1", algo="ppo").resolved().residual
    assert pick is not None
    assert (pick.reward.success_bonus, pick.reward.bonus_per_remaining_step) == (10.0, 3.0)


def test_dry_run_prints_the_resolved_config_and_trains_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from lgrl.cli.main import main

    out = tmp_path / "run"
    argv = ["train", "PickCube-v1", "--method", "dense", "--algo", "td3", "--out", str(out)]
    assert main([*argv, "--normalize-obs", "--dry-run", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    expected = TrainConfig(task="PickCube-v1", method="dense", algo="td3", normalize_obs=True)
    resolved = json.loads(json.dumps(expected.resolved().to_dict()))
    del resolved["ppo"], resolved["sac"]  # only the learner that runs is shown
    assert printed == resolved
    assert printed["td3"]["uniform_warmup"] and printed["td3"]["normalize_obs"]
    assert printed["td3"]["residual_penalty"] == 0.0
    assert not out.exists()


def test_rlpd_resolves_to_an_ensemble_of_layernorm_critics_on_half_demo_batches() -> None:
    sac = TrainConfig(method="rlpd", algo="sac").resolved().sac
    assert (sac.num_critics, sac.critic_subset, sac.critic_layer_norm) == (10, 2, True)
    assert (sac.offline_ratio, sac.actor_q, sac.utd_ratio) == (0.5, "mean", RLPD_UTD)
    assert sac.uniform_warmup and not sac.zero_init_mean
    assert TrainConfig(method="rlpd", algo="sac", utd_ratio=20).resolved().sac.utd_ratio == 20
    # Resolving a resolved (saved) config changes nothing: a resumed run keeps its settings.
    once = TrainConfig(method="rlpd", algo="sac", utd_ratio=8).resolved()
    assert once.resolved() == once


@pytest.mark.parametrize(("utd", "delay"), [(None, int(RLPD_UTD)), (20.0, 20), (0.5, 1)])
def test_rlpd_updates_its_actor_once_per_transition_after_its_critics(
    utd: float | None, delay: int
) -> None:
    """RLPD's reference steps the critics UTD times per env step, then the actor once."""
    from lgrl.rl.sac import SACAgent

    sac = TrainConfig(method="rlpd", algo="sac", utd_ratio=utd).resolved().sac
    assert sac.policy_delay == delay
    assert TrainConfig(method="dense", algo="sac", utd_ratio=utd).resolved().sac.policy_delay == 1
    agent = SACAgent(3, 2, dataclasses.replace(sac, offline_ratio=0.0, learning_starts=64))
    transitions_updated = 0
    for _ in range(64 + 40):
        agent.observe(
            torch.randn(1, 3), torch.rand(1, 2), torch.zeros(1), torch.randn(1, 3),
            torch.zeros(1), torch.zeros(1),
        )  # fmt: skip
        if agent.ready_to_update():
            agent.update()
            transitions_updated += 1
    assert agent.num_actor_updates == agent.num_critic_updates // delay > 0
    if sac.utd_ratio >= 1:  # one actor update per transition, after its UTD critic updates
        assert agent.num_actor_updates == transitions_updated
        assert agent.num_critic_updates == transitions_updated * sac.utd_ratio


def test_plain_policies_start_random_and_lgrl_starts_at_the_base_policy() -> None:
    plain = TrainConfig(method="dense", algo="sac").resolved().sac
    assert plain.uniform_warmup and not plain.zero_init_mean
    residual = TrainConfig(method="lgrl", algo="sac").resolved().sac
    assert not residual.uniform_warmup and residual.zero_init_mean


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"method": "rlpd", "algo": "td3"}, "--method rlpd trains with --algo sac"),
        ({"method": "oracle"}, "unknown method 'oracle'"),
        ({"utd_ratio": 0.0}, "--utd must be > 0"),
    ],
)
def test_impossible_options_are_refused(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(InvalidOptionError, match=message):
        TrainConfig(**overrides).resolved()  # type: ignore[arg-type]


def test_labels_name_the_method_and_its_learner() -> None:
    assert [get_method(name).run_label("td3") for name in METHODS] == [
        "LGRL-TD3",
        "TD3-sparse",
        "TD3-dense",
        "Text2Reward-TD3",
        "RLPD",
    ]


def test_a_dense_reward_baseline_trains_and_reports_beside_llm_only(tmp_path: Path) -> None:
    from lgrl.cli.main import main

    out = tmp_path / "run"
    argv = ["train", "PickCube-v1", "--method", "dense", "--algo", "sac", "--steps", "120"]
    argv += ["--learning-starts", "60", "--eval-every", "120", "--eval-episodes", "1"]
    argv += ["--final-eval-episodes", "1", "--video-episodes", "0", "--out", str(out), "--json"]
    assert main(argv) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["steps"] == 120 and 0.0 <= result["success_rate"] <= 1.0
    assert result["llm_only_success"] > 0.5  # the plan's base policy, the plot's dashed line
    config = json.loads((out / "config.json").read_text())
    assert (config["method"], config["algo"], config["sac"]["uniform_warmup"]) == (
        "dense",
        "sac",
        True,
    )
    assert (out / "plots" / "success.png").exists()
    assert not (out / "plots" / "affordances.png").exists()  # no selector without a plan base
    # The baseline acts from its policy alone: its evaluation reads no plan, so none is needed.
    (out / "plan.json").unlink()
    assert main(["eval", "PickCube-v1", "--policy", str(out), "--episodes", "1", "--json"]) == 0


def _short_run(out: Path, *extra: str) -> list[str]:
    argv = ["train", "PickCube-v1", "--steps", "80", "--learning-starts", "40"]
    argv += ["--eval-every", "80", "--eval-episodes", "1", "--final-eval-episodes", "1"]
    return [*argv, "--video-episodes", "0", "--out", str(out), *extra]


def test_text2reward_trains_on_the_shipped_reward_in_the_sandbox(tmp_path: Path) -> None:
    from lgrl.cli.main import main

    out = tmp_path / "t2r"
    assert main(_short_run(out, "--method", "text2reward")) == 0
    rows = (out / "metrics.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("step,success_rate,mean_return")


def test_a_bad_reward_file_stops_the_run_before_training(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from lgrl.cli.main import main

    bad = tmp_path / "reward.py"
    bad.write_text("import os\n\ndef compute_dense_reward(env, action):\n    return 0.0\n")
    argv = _short_run(tmp_path / "run", "--method", "text2reward", "--reward-file", str(bad))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "import of 'os'" in err[0]
    assert not (tmp_path / "run").exists()  # a refused run leaves no half-made folder


def test_rlpd_needs_demonstrations_and_trains_with_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from lgrl.cli.main import main

    assert main(_short_run(tmp_path / "none", "--method", "rlpd")) == 2
    assert "lgrl demos PickCube-v1" in capsys.readouterr().err
    assert not (tmp_path / "none").exists()
    demos = tmp_path / "demos.npz"
    assert main(["demos", "PickCube-v1", "--n", "1", "--out", str(demos)]) == 0
    out = tmp_path / "rlpd"
    # The motion-planned demo takes more than PickCube's 30 steps: refused in one line ...
    argv = _short_run(out, "--method", "rlpd", "--demos", str(demos), "--utd", "1")
    assert main(argv) == 2
    assert "fits a 30-step episode" in capsys.readouterr().err
    assert not out.exists()  # so the corrected command below starts afresh, unasked
    # ... and used in an episode long enough for it.
    assert main([*argv, "--episode-steps", "100"]) == 0
    config = json.loads((out / "config.json").read_text())
    assert (config["sac"]["num_critics"], config["sac"]["offline_ratio"]) == (10, 0.5)
