"""What one RLPD critic update costs on this machine, beside a TD3/SAC twin critic.

    .venv/bin/python benchmarks/rlpd_update_time.py [--threads 1] [--repeats 50]

Times a forward, backward and Adam step of :class:`lgrl.rl.networks.QEnsemble` on a batch of 256
(PickCube's 42-dim observation, 7-dim action, 256x256 hidden layers): 10 LayerNorm members as RLPD
uses, and 2 plain members as TD3 and SAC use. Multiply by the update-to-data ratio for the
learner's cost per env step; this is what decides which UTD a CPU benchmark can afford.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from lgrl.rl.networks import QEnsemble

OBS_DIM, ACT_DIM, BATCH = 42, 7, 256


def step_ms(critic: QEnsemble, repeats: int) -> float:
    """Median wall time (ms) of one critic update, after 3 warm-up updates."""
    optimizer = torch.optim.Adam(critic.parameters(), lr=3e-4)
    obs, action = torch.randn(BATCH, OBS_DIM), torch.randn(BATCH, ACT_DIM)
    times = []
    for i in range(repeats + 3):
        started = time.perf_counter()
        loss = critic(obs, action).square().mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if i >= 3:
            times.append((time.perf_counter() - started) * 1e3)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (trainer default 1)")
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    rlpd = step_ms(
        QEnsemble(OBS_DIM, ACT_DIM, [256, 256], "relu", 10, layer_norm=True), args.repeats
    )
    twin = step_ms(QEnsemble(OBS_DIM, ACT_DIM, [256, 256], "relu", 2), args.repeats)
    print(f"critic update, batch {BATCH}, {args.threads} thread(s), median of {args.repeats}:")
    print(f"  RLPD, 10 LayerNorm critics: {rlpd:.1f} ms")
    print(f"  twin critic (TD3/SAC):      {twin:.1f} ms")
    print(f"  ratio: {rlpd / twin:.1f}x")


if __name__ == "__main__":
    main()
