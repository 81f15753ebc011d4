"""lgrl: LLM-guided RL for robot manipulation.

``lgrl.train(task, **options)``, ``lgrl.evaluate(task, policy, **options)`` and
``lgrl.plan(task, **options)`` run the commands of the same names in this process, with their
option names and defaults (:mod:`lgrl.api`); they load on first use, so ``import lgrl`` stays
light.
"""

import sys
import warnings
from importlib import import_module
from typing import TYPE_CHECKING, Any

from lgrl.deprecation import LgrlDeprecationWarning

if TYPE_CHECKING:
    from lgrl.api import evaluate, plan

__version__ = "0.2.0"
__all__ = ["__version__", "evaluate", "plan", "train"]

# Renamed plug-in names warn where a user's task module uses them, which Python's default filters
# hide (they show a DeprecationWarning only in __main__). Warning options the user gave (-W,
# PYTHONWARNINGS) are left to decide.
if not sys.warnoptions:
    warnings.filterwarnings("default", category=LgrlDeprecationWarning)


def __getattr__(name: str) -> Any:
    if name in ("evaluate", "plan"):
        return getattr(import_module("lgrl.api"), name)
    if name == "train":  # the package, callable as lgrl.api.train
        return import_module("lgrl.train")
    raise AttributeError(f"module 'lgrl' has no attribute {name!r}")
