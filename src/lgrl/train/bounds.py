"""The least value of each count in a ``TrainConfig``, and the most of each ratio: one table each
for the library and the CLI.

``lgrl.train.trainer.validate`` refuses a smaller value from a library caller; ``lgrl train``
refuses it where argparse reads the option (``lgrl.cli.train``), naming the option. Both read this
table, so they cannot disagree. It imports nothing: the CLI builds its parser without torch.
"""

from __future__ import annotations

LEAST_COUNTS: dict[str, int] = {
    "total_steps": 1,
    "num_envs": 1,
    "episode_steps": 1,
    "eval_every": 1,
    "eval_episodes": 1,
    "final_eval_episodes": 1,
    "checkpoint_every": 1,
    "video_episodes": 0,
}

#: The most of each ratio in a ``TrainConfig``. An off-policy learner takes ``utd_ratio`` gradient
#: steps per collected transition: published methods use up to 20 (RLPD, REDQ), while thousands
#: make every env step wait minutes for the learner, which only looks like a hung run.
MOST_RATIOS: dict[str, float] = {
    "utd_ratio": 100.0,
}
