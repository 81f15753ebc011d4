"""Training and evaluation of LGRL agents: configs, run directories, the loop, evaluation.

The package is also the function ``lgrl.train(task, **options)`` (:func:`lgrl.api.train`):
``lgrl train`` in this process, with the command's option names and defaults.
"""

import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from lgrl.train.trainer import TrainResult


class _CallableModule(types.ModuleType):
    """``lgrl.train`` is a package and, called, :func:`lgrl.api.train`."""

    def __call__(self, task: str, **options: Any) -> "TrainResult":
        from lgrl.api import train

        return train(task, **options)


sys.modules[__name__].__class__ = _CallableModule
