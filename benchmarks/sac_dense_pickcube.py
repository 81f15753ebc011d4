"""Does our from-scratch SAC learn where its reference does? SAC on ManiSkill's normalised dense
reward, PickCube-v1, 500k env steps: the budget and settings of ManiSkill's own SAC baseline
(``examples/baselines/sac/sac.py`` in the ManiSkill repository, state observations).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/sac_dense_pickcube.py --out runs/sac-dense-pick

Resumable: run the same command again and it continues from the run's last checkpoint, with the
settings it started with and its replay buffer. It prints the evaluation curve (50 evaluation episodes at the end) from
``metrics.csv``. Settings that differ from ours by default, each as that reference sets it:

- episode length 50 (ManiSkill's PickCube-v1 length, its ``num_steps``), success at any step;
- discount 0.8 (``gamma``); bootstrapping through success and time limits (``bootstrap_at_done``
  "always": the dense method's training env ignores terminations);
- critics with LayerNorm (``q_layer_norm``), three hidden layers of 256 (its networks);
- 4,000 uniform random steps before learning (``learning_starts``), update-to-data ratio 0.5 (its
  README's PickCube command, ``--utd=0.5``);
- batch 256 (CleanRL's SAC), below its 4096, for a 1-core CPU learner; control mode ``pd_ee_delta_pose`` (lgrl's,
  where the reference defaults to joint control).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path

from lgrl.bench.spec import keeping_experience
from lgrl.rl.sac import SACConfig
from lgrl.train.config import TrainConfig, config_from_dict
from lgrl.train.rundir import RunDir
from lgrl.train.trainer import Trainer

REFERENCE_SAC = SACConfig(
    gamma=0.8,
    critic_layer_norm=True,
    hidden_sizes=(256, 256, 256),
    learning_starts=4_000,
    utd_ratio=0.5,
    batch_size=256,
)


def config(steps: int, seed: int, eval_every: int) -> TrainConfig:
    return TrainConfig(
        task="PickCube-v1",
        method="dense",
        algo="sac",
        total_steps=steps,
        num_envs=1,
        seed=seed,
        episode_steps=50,
        eval_every=eval_every,
        eval_episodes=20,
        final_eval_episodes=50,
        checkpoint_every=eval_every,
        save_buffer=True,  # a resumed run goes on with its data, as ``lgrl bench`` runs do
        video_episodes=0,
        sac=dataclasses.replace(REFERENCE_SAC, seed=seed),
        utd_ratio=REFERENCE_SAC.utd_ratio,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("runs/sac-dense-pickcube"))
    parser.add_argument("--steps", type=int, default=500_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=25_000)
    args = parser.parse_args()
    run_dir = RunDir(args.out)
    if not run_dir.result.exists():
        resume = run_dir.checkpoint.exists()
        settings = config(args.steps, args.seed, args.eval_every)
        if resume:  # the settings it started with, its buffer kept from now on if it was not
            settings = keeping_experience(config_from_dict(run_dir.read_json(run_dir.config)))
        Trainer(settings, run_dir, resume=resume).run()
    with open(run_dir.root / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    print("step,success_rate,episodes,sps")
    for row in rows:
        print(f"{row['step']},{float(row['success_rate']):.2f},{row['episodes']},{row['sps']}")


if __name__ == "__main__":
    main()
