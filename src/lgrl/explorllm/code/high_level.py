# provenance: AUTHORED REFERENCE code policy, hand-written by the lgrl developers (not model output).
# It is what `lgrl` uses when no LLM is configured, and runs only inside lgrl's sandbox.
# mypy: ignore-errors
import numpy as np


def choose_action(state):
    """High-level code: which primitive, on which object.

    state.holding: whether the suction cup holds a letter; state.held: its letter index or -1.
    state.letters (L, 2) and state.bowls (B, 2): detected xy of each letter and bowl (metres).
    state.targets (L,): for each letter the bowl index the command puts it in, or -1.
    state.bowl_radius: inner radius of a bowl (metres).
    Returns (primitive, index): (0, i) picks letter i, (1, j) places the held letter in bowl j.
    """
    if state.holding:
        bowl = int(state.targets[state.held])
        if bowl >= 0:
            return 1, bowl
        # The wrong letter: put it down in a bowl that no letter is meant for, to free the cup.
        wanted = [int(t) for t in state.targets]
        spare = [j for j in range(len(state.bowls)) if j not in wanted]
        return 1, spare[0] if spare else 0
    first = -1
    for i in range(len(state.letters)):
        bowl = int(state.targets[i])
        if bowl < 0:
            continue
        if first < 0:
            first = i
        away = np.linalg.norm(state.letters[i] - state.bowls[bowl])
        if away > state.bowl_radius:
            return 0, i
    return 0, max(first, 0)
