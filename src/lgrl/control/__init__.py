"""World-frame end-effector commands -> ``pd_ee_delta_pose`` actions."""

from lgrl.control.ee import EEDeltaPoseMapping

__all__ = ["EEDeltaPoseMapping"]
