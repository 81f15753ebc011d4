# provenance: AUTHORED REFERENCE code policy, hand-written by the lgrl developers (not model output).
# It is what `lgrl` uses when no LLM is configured, and runs only inside lgrl's sandbox.
# mypy: ignore-errors
import numpy as np


def affordance(crop, primitive):
    """Low-level code: a heat-map over a world-aligned RGB-D crop (4, C, C), channel 3 the height
    above the table in metres; column runs along +x, row along +y, the centre is the detection.

    Pick (primitive 0): suction needs solid material, so weight the pixels as high as a lying letter
    (about 1 cm; not the table, not a 3.5 cm bowl wall), nearest the centre first. Place
    (primitive 1): aim at the centre of the bowl's wall ring, which corrects the detection's error.
    """
    height = crop[3]
    size = height.shape[-1]
    rows, cols = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    mid = (size - 1) / 2.0
    near = np.exp(-((rows - mid) ** 2 + (cols - mid) ** 2) / (2.0 * (size / 4.0) ** 2))
    if primitive == 0:
        solid = np.logical_and(height > 0.005, height < 0.02)
        heat = solid * near
        if heat.sum() <= 0:
            heat = near
        return heat**4
    wall = height > 0.025
    if wall.sum() < 3:
        return near
    r = (rows * wall).sum() / wall.sum()
    c = (cols * wall).sum() / wall.sum()
    return np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / 2.0)
