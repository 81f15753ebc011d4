"""Demonstrations for RLPD: made by ManiSkill's motion planners, stored with a checksum, loaded
into an offline replay buffer.

- :mod:`lgrl.demos.generate`: plan, convert to ``pd_ee_delta_pose``, replay in the project's env;
- :mod:`lgrl.demos.storage`: the ``.npz`` format, :func:`save_demos` / :func:`load_demos`;
- :mod:`lgrl.demos.buffer`: :func:`demo_replay_buffer` for ``SACAgent.set_offline_buffer``.

Generation imports the simulator and the motion planner; it is left out of this package's
namespace so that loading demos for training does not import mplib.
"""

from lgrl.demos.buffer import demo_replay_buffer, fill_replay_buffer
from lgrl.demos.storage import DemoFileError, DemoSet, load_demos, save_demos

__all__ = [
    "DemoFileError",
    "DemoSet",
    "demo_replay_buffer",
    "fill_replay_buffer",
    "load_demos",
    "save_demos",
]
