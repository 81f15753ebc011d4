"""ExploRLLM's short-horizon task: "Pick the [letter] and place it in the [color] bowl"."""

from __future__ import annotations

import torch
from mani_skill.utils.registration import register_env

from lgrl.explorllm.tabletop.base import LetterTabletopEnv
from lgrl.explorllm.tasks import PLACE_LETTER_IN_BOWL


@register_env(PLACE_LETTER_IN_BOWL.task_id, max_episode_steps=PLACE_LETTER_IN_BOWL.episode_steps)
class PlaceLetterInBowlEnv(LetterTabletopEnv):
    """**Task Description:**
    "Pick the [letter] and place it in the [color] bowl" (ExploRLLM's short-horizon task): three
    distinct letters and three bowls of distinct colours; the command names one letter and one bowl.

    **Randomizations:** as :class:`LetterTabletopEnv`; each letter's colour is uniform over the
    split's colours (so colour does not identify the letter); the target letter and bowl are uniform.

    **Success Conditions:**
    - the target letter rests in the target bowl (``letter_in_bowl``) and is not held
    """

    def _sample_command(self, idx: torch.Tensor) -> None:
        b = len(idx)
        self.letter_colors[idx] = torch.randint(len(self.color_names), (b, self.num_letters))
        self.target_letter[idx] = torch.randint(self.num_letters, (b,))
        self.target_bowl[idx] = torch.randint(self.num_bowls, (b,))

    def command(self) -> torch.Tensor:
        """(N, 2): target letter slot, target bowl slot."""
        return torch.stack([self.target_letter, self.target_bowl], dim=1)

    def instruction(self, env: int = 0) -> str:
        letter = self.letter_name(env, int(self.target_letter[env]))
        color = self.color_name(self.bowl_colors[env, self.target_bowl[env]])
        return f"Pick the {letter} and place it in the {color} bowl"

    def letters_placed(self, in_bowl: torch.Tensor | None = None) -> torch.Tensor:
        in_bowl = self.letter_in_bowl() if in_bowl is None else in_bowl
        rows = torch.arange(self.num_envs)
        return (in_bowl[rows, self.target_letter] == self.target_bowl).long()

    def evaluate(self) -> dict[str, torch.Tensor]:
        in_bowl = self.letter_in_bowl()
        return {"success": self.letters_placed(in_bowl) == 1, **self._common_info(in_bowl)}

    def oracle_target(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The commanded letter and bowl."""
        return self.target_letter.clone(), self.target_bowl.clone()
