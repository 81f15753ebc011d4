"""lgrl: LLM-guided RL for robot manipulation."""

import sys
import warnings

from lgrl.deprecation import LgrlDeprecationWarning

__version__ = "0.2.0"

# Renamed plug-in names warn where a user's task module uses them, which Python's default filters
# hide (they show a DeprecationWarning only in __main__). Warning options the user gave (-W,
# PYTHONWARNINGS) are left to decide.
if not sys.warnoptions:
    warnings.filterwarnings("default", category=LgrlDeprecationWarning)
