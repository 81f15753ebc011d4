"""``lgrl train --method``: each baseline resolves to its learner's settings, refuses what it
cannot train with, and trains through the same loop as LGRL."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lgrl.errors import InvalidOptionError
from lgrl.train.config import TrainConfig
from lgrl.train.methods import METHODS, RLPD_UTD, get_method


def test_rlpd_resolves_to_an_ensemble_of_layernorm_critics_on_half_demo_batches() -> None:
    sac = TrainConfig(method="rlpd", algo="sac").resolved().sac
    assert (sac.num_critics, sac.critic_subset, sac.critic_layer_norm) == (10, 2, True)
    assert (sac.offline_ratio, sac.actor_q, sac.utd_ratio) == (0.5, "mean", RLPD_UTD)
    assert sac.uniform_warmup and not sac.zero_init_mean
    assert TrainConfig(method="rlpd", algo="sac", utd_ratio=20).resolved().sac.utd_ratio == 20
    # Resolving a resolved (saved) config changes nothing: a resumed run keeps its settings.
    once = TrainConfig(method="rlpd", algo="sac", utd_ratio=8).resolved()
    assert once.resolved() == once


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


def test_rlpd_needs_demonstrations_and_trains_with_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from lgrl.cli.main import main

    assert main(_short_run(tmp_path / "none", "--method", "rlpd")) == 2
    assert "lgrl demos PickCube-v1" in capsys.readouterr().err
    demos = tmp_path / "demos.npz"
    assert main(["demos", "PickCube-v1", "--n", "1", "--out", str(demos)]) == 0
    out = tmp_path / "rlpd"
    assert main(_short_run(out, "--method", "rlpd", "--demos", str(demos), "--utd", "1")) == 0
    config = json.loads((out / "config.json").read_text())
    assert (config["sac"]["num_critics"], config["sac"]["offline_ratio"]) == (10, 0.5)
