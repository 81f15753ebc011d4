"""The signals that ask a run to stop, and who handles them.

Ctrl-C sends SIGINT to the whole foreground process group; ``timeout``, ``docker stop``, SLURM and
Kubernetes send SIGTERM, often to the whole group too. Only the learner's process may act on them
(it checkpoints, then closes its workers: :mod:`lgrl.train.stopping`); a worker that died of the
signal first would take the run's unsaved steps with it.
"""

from __future__ import annotations

import signal

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def leave_stop_signals_to_the_parent() -> None:
    """In a worker process (a simulator, a sandbox child): ignore the stop signals. The worker
    still ends when its parent closes it or its pipe closes, and SIGKILL still ends it."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
