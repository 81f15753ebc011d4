# provenance: AUTHORED REFERENCE code policy, hand-written by the lgrl developers (not model output).
# A deliberately naive low-level candidate: act at the detection itself. It runs only in the sandbox.
# mypy: ignore-errors
import numpy as np


def affordance(crop, primitive):
    """Low-level code: a heat-map over the crop, all mass on its centre pixel(s)."""
    size = crop.shape[-1]
    heat = np.zeros((size, size))
    mid = size // 2
    heat[mid - 1 : mid + 1, mid - 1 : mid + 1] = 1.0
    return heat
