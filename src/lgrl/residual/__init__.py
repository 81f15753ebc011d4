"""LGRL's residual layer: the plan-driven base policy plus a learned residual, and its rewards."""
