"""What RLPD's learner costs per env step on this machine, measured side by side in one run.

    .venv/bin/python benchmarks/rlpd_update_time.py [--threads 1] [--repeats 30] [--utd 4]

On PickCube's sizes (42-dim observation, 7-dim action, 256x256 hidden layers, batch 256), with
RLPD's resolved config (``lgrl train --method rlpd --dry-run``) and its offline half off (the
batch is sampled from one pre-filled buffer; the cost is the networks'):

1. one critic update of RLPD's 10 LayerNorm critics, and of the twin critic TD3 and SAC use;
2. one actor step through the 10 critics (SAC's actor loss, its backward pass and an Adam step;
   no temperature update), with and without the critic's parameter gradients (lgrl skips them:
   ``lgrl.rl.networks.no_parameter_grads``);
3. the learner's time per env step (``SACAgent.update`` after one transition) with the actor
   after every critic update (``policy_delay=1``, lgrl's RLPD until the fifteenth session) and
   once per transition (``policy_delay`` = UTD, RLPD's reference), and their ratio.

Rows run in interleaved rounds, so a change in machine load touches all of them alike; each
figure is the median over rounds. This decides which UTD a CPU benchmark can afford.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import statistics
import time
from collections.abc import Callable

import torch

from lgrl.rl.networks import QEnsemble, no_parameter_grads
from lgrl.rl.sac import SACAgent
from lgrl.train.config import TrainConfig

OBS_DIM, ACT_DIM, BATCH = 42, 7, 256


def rlpd_agent(utd: float, policy_delay: int | None = None) -> SACAgent:
    """RLPD's resolved learner over a buffer already past ``learning_starts``."""
    config = TrainConfig(task="PickCube-v1", method="rlpd", algo="sac", utd_ratio=utd).resolved()
    sac = dataclasses.replace(config.sac, offline_ratio=0.0, buffer_size=20_000)
    if policy_delay is not None:
        sac = dataclasses.replace(sac, policy_delay=policy_delay)
    agent = SACAgent(OBS_DIM, ACT_DIM, sac)
    fill = sac.learning_starts + BATCH
    obs, next_obs = torch.randn(2, fill, OBS_DIM)
    # Straight into the buffer, not through ``observe``: the fill earns no update credit, so
    # each timed env step takes only the updates its own transition earns.
    action = torch.rand(fill, ACT_DIM) * 2 - 1
    agent.buffer.add(obs, action, torch.randn(fill), next_obs, torch.zeros(fill, dtype=torch.bool))
    return agent


def one_env_step(agent: SACAgent) -> Callable[[], None]:
    obs = torch.randn(1, OBS_DIM)
    no_end = torch.zeros(1, dtype=torch.bool)

    def step() -> None:
        agent.observe(obs, torch.zeros(1, ACT_DIM), torch.zeros(1), obs, no_end, no_end)
        agent.update()

    return step


def critic_update(critic: QEnsemble) -> Callable[[], None]:
    optimizer = torch.optim.Adam(critic.parameters(), lr=3e-4)
    obs, action = torch.randn(BATCH, OBS_DIM), torch.randn(BATCH, ACT_DIM)

    def step() -> None:
        loss = critic(obs, action).square().mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    return step


def actor_update(agent: SACAgent, critic_grads: bool) -> Callable[[], None]:
    """SAC's actor loss through the agent's critics, its backward pass and an Adam step."""
    obs = torch.randn(BATCH, OBS_DIM)
    generator = torch.Generator().manual_seed(0)
    optimizer = torch.optim.Adam(agent.actor.parameters(), lr=3e-4)

    def step() -> None:
        action, logp = agent.actor.sample(obs, generator)
        skip = contextlib.nullcontext() if critic_grads else no_parameter_grads(agent.critic)
        with skip:
            q = agent.critic(obs, action).mean(0)
        loss = (0.1 * logp - q).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        agent.critic.zero_grad(set_to_none=True)

    return step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (trainer default 1)")
    parser.add_argument("--repeats", type=int, default=30, help="rounds; each times every row")
    parser.add_argument("--utd", type=float, default=4.0, help="RLPD's update-to-data ratio")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    actor_agent = rlpd_agent(args.utd)
    rows: dict[str, Callable[[], None]] = {
        "critic update, 10 LayerNorm critics (RLPD)": critic_update(
            QEnsemble(OBS_DIM, ACT_DIM, [256, 256], "relu", 10, layer_norm=True)
        ),
        "critic update, twin critic (TD3/SAC)": critic_update(
            QEnsemble(OBS_DIM, ACT_DIM, [256, 256], "relu", 2)
        ),
        "actor step with the critic's gradients": actor_update(actor_agent, critic_grads=True),
        "actor step without them (as lgrl's update)": actor_update(actor_agent, critic_grads=False),
        "env step, actor every critic update": one_env_step(rlpd_agent(args.utd, 1)),
        "env step, actor once per transition (lgrl)": one_env_step(rlpd_agent(args.utd)),
    }
    times: dict[str, list[float]] = {name: [] for name in rows}
    for fn in rows.values():
        fn()  # warm-up
    for _ in range(args.repeats):
        for name, fn in rows.items():
            started = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - started) * 1e3)
    ms = {name: statistics.median(t) for name, t in times.items()}
    print(f"RLPD at UTD {args.utd:g}, batch {BATCH}, {args.threads} thread(s), median of "
          f"{args.repeats} interleaved rounds:")  # fmt: skip
    for name, value in ms.items():
        print(f"  {name:<46} {value:7.1f} ms")
    before, now = (
        ms["env step, actor every critic update"],
        ms["env step, actor once per transition (lgrl)"],
    )
    print(f"  learner time per env step, before / now: {before / now:.2f}x")


if __name__ == "__main__":
    main()
