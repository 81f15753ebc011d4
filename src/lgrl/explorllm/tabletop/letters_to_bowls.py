"""ExploRLLM's long-horizon task: "Put all letters in the bowl of the corresponding color"."""

from __future__ import annotations

import torch
from mani_skill.utils.registration import register_env

from lgrl.explorllm.tabletop.base import LetterTabletopEnv
from lgrl.explorllm.tasks import LETTERS_TO_BOWLS


@register_env(LETTERS_TO_BOWLS.task_id, max_episode_steps=LETTERS_TO_BOWLS.episode_steps)
class LettersToBowlsEnv(LetterTabletopEnv):
    """**Task Description:**
    "Put all letters in the bowl of the corresponding color" (ExploRLLM's long-horizon task): three
    letters, each coloured like one of the three bowls (a one-to-one match).

    **Randomizations:** as :class:`LetterTabletopEnv`; the letter-to-bowl matching is a uniform
    permutation.

    **Success Conditions:**
    - every letter rests in the bowl of its colour and none is held
    """

    progress_reward = 1.0

    def _sample_command(self, idx: torch.Tensor) -> None:
        perm = torch.rand(len(idx), self.num_bowls).argsort(dim=1)[:, : self.num_letters]
        self.letter_to_bowl[idx] = perm
        self.letter_colors[idx] = torch.gather(self.bowl_colors[idx], 1, perm)

    def command(self) -> torch.Tensor:
        """(N, n_l): the bowl slot each letter belongs in."""
        return self.letter_to_bowl.clone()

    def instruction(self, env: int = 0) -> str:
        return LETTERS_TO_BOWLS.instruction

    def letters_placed(self, in_bowl: torch.Tensor | None = None) -> torch.Tensor:
        in_bowl = self.letter_in_bowl() if in_bowl is None else in_bowl
        return (in_bowl == self.letter_to_bowl).sum(dim=1)

    def evaluate(self) -> dict[str, torch.Tensor]:
        in_bowl = self.letter_in_bowl()
        correct = self.letters_placed(in_bowl)
        return {
            "success": correct == self.num_letters,
            "num_correct": correct,
            **self._common_info(in_bowl),
        }

    def oracle_target(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The held letter, else the first letter not yet in its bowl; and that letter's bowl."""
        rows = torch.arange(self.num_envs)
        wrong = self.letter_in_bowl() != self.letter_to_bowl
        slot = torch.where(self.held >= 0, self.held, wrong.float().argmax(dim=1))
        return slot, self.letter_to_bowl[rows, slot]
