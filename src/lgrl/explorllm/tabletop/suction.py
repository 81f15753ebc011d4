"""The suction cup's two primitives, one RL step each: pick at a table position, place there.

- **pick(xy)** wakes the letters, puts the cup above ``xy`` and lowers it. PhysX reports contact
  pairs within the contact offset (2 cm) with their separation, so each lowering step (1 cm) checks
  the cup's contacts with letters whose normal is roughly vertical and, once one is within reach,
  lowers the cup by exactly that separation: the cup rests on the letter without pushing it. The
  touched letter is held by stiffening the slack drive between the cup's anchor and that letter
  (made once per letter at scene load) and lifted to the carry height. A cup that reaches the table touched nothing: the pick failed (a *low-level
  error*). Over the centre of an O the cup (a 14 mm square) passes through the hole (radius 18 mm).
- **place(xy)** carries the held letter above ``xy``, lowers it the same way until the letter is
  about to touch something (table, bowl, another letter), makes the drive slack again and lets
  physics settle.

They run on the CPU simulator (one env per process): runtime drives and per-contact separations are
not available on the GPU simulator. A mixin of the tabletop env.
"""

from __future__ import annotations

import math
from typing import Any

import sapien
import torch
from mani_skill.utils.structs.actor import Actor
from mani_skill.utils.structs.pose import Pose

from lgrl.explorllm.letters import LETTER_THICKNESS
from lgrl.explorllm.tabletop.scene import TabletopScene, dynamic_body, sub_scene_entities
from lgrl.geometry import pose_compose, pose_inverse

PICK, PLACE = 0, 1


class SuctionPrimitives(TabletopScene):
    """``execute`` and what it needs; per-env state (``held``, the last step's outcome) lives on
    the env, reset by its episode initialisation."""

    letter_ids: torch.Tensor
    held: torch.Tensor
    low_level_errors: torch.Tensor
    last_pick_failed: torch.Tensor
    last_invalid: torch.Tensor
    last_progress: torch.Tensor
    last_tip_height: torch.Tensor

    # Heights of the cup's tip above the table (m).
    approach_height: float = 0.06
    carry_height: float = 0.12
    descent_step: float = 0.01  # < the contact offset (0.02), so no touch is ever stepped over
    release_gap: float = 0.001  # a placed letter is released this far above what it lands on
    settle_steps: int = 60  # at most, after a release (0.3 s at 200 Hz)
    suction_stiffness: float = 1e4  # drive gains (acceleration mode) while a letter is held
    suction_damping: float = 200.0

    def letters_placed(self, in_bowl: torch.Tensor | None = None) -> torch.Tensor:
        """(N,) how many letters rest in the bowl the command wants them in; per task.
        ``in_bowl`` is ``letter_in_bowl()`` when the caller has it already."""
        raise NotImplementedError

    def execute(
        self, primitive: int | torch.Tensor, xy: torch.Tensor, env_mask: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """Run one pick (0) or place (1) primitive per env at world ``xy`` (N, 2) (or (2,)).

        ``primitive`` is an int or an (N,) tensor; ``env_mask`` (N,) limits which envs act. Returns
        (N,) tensors: ``picked`` (a letter was attached), ``placed`` (a held letter was released),
        ``pick_failed`` (a pick that attached nothing: a low-level error), ``invalid`` (pick while
        holding, or place with nothing held: nothing happens), ``slot`` (letter picked or placed,
        -1 if none) and ``tip_height`` (where the cup's tip stopped descending: on a letter, or 0 on
        the table; for a place, where the letter was released; NaN where nothing ran).
        """
        n = self.num_envs
        xy = torch.as_tensor(xy, dtype=torch.float32).cpu().reshape(-1, 2).expand(n, 2)
        k = torch.as_tensor(primitive).cpu().reshape(-1).expand(n).round().long()
        mask = torch.ones(n, dtype=torch.bool) if env_mask is None else env_mask.cpu().bool()
        slot = self.held.clone()
        self.last_tip_height = torch.full((n,), math.nan)
        placed_before = self.letters_placed()
        picked, pick_failed, invalid_pick = self._pick(xy, mask & (k == PICK))
        placed, invalid_place = self._place(xy, mask & (k != PICK))
        self.last_progress = self.letters_placed() - placed_before
        slot = torch.where(picked, self.held, torch.where(placed, slot, torch.full_like(slot, -1)))
        self.last_pick_failed = pick_failed
        self.last_invalid = invalid_pick | invalid_place
        self.low_level_errors += pick_failed.long()
        return {
            "picked": picked,
            "placed": placed,
            "pick_failed": pick_failed,
            "invalid": self.last_invalid.clone(),
            "slot": slot,
            "tip_height": self.last_tip_height.clone(),
        }

    # ------------------------------------------------------------------ poses
    def _set_pose(
        self, actor: Actor, idx: torch.Tensor, p: torch.Tensor, q: torch.Tensor | None
    ) -> None:
        """Set ``actor``'s pose in the envs ``idx`` (others untouched) and zero its velocity."""
        if len(idx) == 0:
            return
        raw = actor.pose.raw_pose.clone()
        raw[idx, :3] = p
        if q is not None:
            raw[idx, 3:] = q
        actor.set_pose(Pose.create(raw))
        if actor.px_body_type == "dynamic":
            lin, ang = actor.linear_velocity.clone(), actor.angular_velocity.clone()
            lin[idx] = 0.0
            ang[idx] = 0.0
            actor.set_linear_velocity(lin)
            actor.set_angular_velocity(ang)

    def _set_cup(self, idx: torch.Tensor, tip: torch.Tensor) -> None:
        """Move the cup and the suction anchor that rides with it (tip positions, envs ``idx``)."""
        self._set_pose(self.cup, idx, tip, None)
        self._set_pose(self.suction_anchor, idx, tip, None)

    def _held_in_cup(self, envs: torch.Tensor) -> torch.Tensor:
        """(len(envs), 7) pose of each held letter in its cup's frame."""
        rows = []
        for i in envs.tolist():
            k = int(self.letter_ids[i, self.held[i]])
            cup = self.cup.pose.raw_pose[i : i + 1]
            rows.append(pose_compose(pose_inverse(cup), self.letters[k].pose.raw_pose[i : i + 1]))
        return torch.cat(rows) if rows else torch.zeros(0, 7)

    def _move_cup_with_letter(self, envs: torch.Tensor, tip: torch.Tensor) -> None:
        """Teleport cups (and the letters they hold, rigidly) in ``envs`` to tip positions."""
        if len(envs) == 0:
            return
        in_cup = self._held_in_cup(envs)
        self._set_cup(envs, tip)
        cup = self.cup.pose.raw_pose[envs]
        letter = pose_compose(cup, in_cup)
        for row, i in enumerate(envs.tolist()):
            k = int(self.letter_ids[i, self.held[i]])
            sel = torch.tensor([i])
            self._set_pose(
                self.letters[k], sel, letter[row : row + 1, :3], letter[row : row + 1, 3:]
            )

    # ------------------------------------------------------------------ contacts
    def _wake_letters(self) -> None:
        # A moved kinematic body does not wake sleeping bodies, and sleeping pairs report no contacts.
        for actor in self.letters:
            for entity in sub_scene_entities(actor):
                dynamic_body(entity).wake_up()

    def _cup_contacts(
        self, moving: torch.Tensor, held_body: bool
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per env, the smallest separation (inf if none) of a roughly vertical contact of the cup
        with a letter (``held_body=False``), or of the held letter with anything but the cup; and
        the letter touched (-1 when none, or not a letter)."""
        n = self.num_envs
        sep = torch.full((n,), math.inf)
        touched = torch.full((n,), -1, dtype=torch.long)
        held_names: dict[str, int] = {}
        if held_body:
            for i in torch.nonzero(moving).flatten().tolist():
                k = int(self.letter_ids[i, self.held[i]])
                held_names[sub_scene_entities(self.letters[k])[i].name] = i
        for contact in self.scene.px.get_contacts():
            names = (contact.bodies[0].entity.name, contact.bodies[1].entity.name)
            for a, other in ((0, 1), (1, 0)):
                env = (held_names if held_body else self._cup_env_of_entity).get(names[a])
                if env is None or not bool(moving[env]):
                    continue
                if held_body and names[other] in self._cup_env_of_entity:
                    continue
                hit = self._letter_of_entity.get(names[other])
                if not held_body and hit is None:
                    continue
                for point in contact.points:
                    if abs(float(point.normal[2])) > 0.5 and point.separation < sep[env]:
                        sep[env] = float(point.separation)
                        touched[env] = -1 if hit is None else hit[1]
        return sep, touched

    # ------------------------------------------------------------------ suction
    def _load_scene(self, options: dict[str, Any]) -> None:
        super()._load_scene(options)
        self._create_drives()

    def _create_drives(self) -> None:
        """One drive per (env, letter) from the suction anchor to the letter, created slack
        (zero stiffness: it exerts nothing); suction engages one by stiffening it at run time.

        The anchor rides with the cup and has no collision shapes: PhysX turns off collisions
        between a joint's two bodies, and the cup must keep touching the letters. (A drive created
        at each pick and removed at release would also do; it was set aside while chasing a crash
        that turned out to come from SAPIEN's cylinder collision shapes, now replaced by boxes.)
        """
        self._drives: list[list[Any]] = []
        anchors = sub_scene_entities(self.suction_anchor)
        for i in range(self.num_envs):
            row = []
            for letter in self.letters:
                body = sub_scene_entities(letter)[i]
                drive = self.scene.sub_scenes[i].create_drive(
                    anchors[i], sapien.Pose(), body, sapien.Pose()
                )
                row.append(drive)
            self._drives.append(row)
        self._attached: list[int | None] = [None] * self.num_envs

    def _set_suction(self, env: int, letter: int, stiffness: float, damping: float) -> None:
        drive = self._drives[env][letter]
        for axis in ("x", "y", "z"):
            getattr(drive, f"set_drive_property_{axis}")(stiffness, damping, mode="acceleration")
        drive.set_drive_property_slerp(stiffness, damping, mode="acceleration")

    def _attach(self, env: int, letter: int) -> None:
        """Suction on: hold the letter at its current pose relative to the cup with a stiff drive
        (acceleration mode, so the same gains hold any letter)."""
        anchor = sub_scene_entities(self.suction_anchor)[env]
        body = sub_scene_entities(self.letters[letter])[env]
        self._drives[env][letter].set_drive_target(anchor.pose.inv() * body.pose)
        self._set_suction(env, letter, self.suction_stiffness, self.suction_damping)
        self._attached[env] = letter

    def _release(self, env: int) -> None:
        """Suction off: make the active drive slack again, if any."""
        letter = self._attached[env]
        if letter is not None:
            self._set_suction(env, letter, 0.0, 0.0)
            self._attached[env] = None

    # ------------------------------------------------------------------ the primitives
    def _pick(self, xy: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, ...]:
        n = self.num_envs
        invalid = mask & (self.held >= 0)
        active = mask & ~invalid
        picked = torch.zeros(n, dtype=torch.bool)
        if not bool(active.any()):
            return picked, torch.zeros(n, dtype=torch.bool), invalid
        self._wake_letters()
        tip = torch.zeros(n, 3)
        tip[:, :2] = xy
        tip[:, 2] = self.approach_height
        moving = active.clone()
        touched = torch.full((n,), -1, dtype=torch.long)
        while bool(moving.any()):
            self._set_cup(torch.nonzero(moving).flatten(), tip[moving])
            self.scene.step()
            sep, hit = self._cup_contacts(moving, held_body=False)
            reach = moving & (sep <= self.descent_step)
            tip[reach, 2] -= sep[reach].clamp(min=0.0)
            touched[reach] = hit[reach]
            moving &= ~reach
            tip[moving, 2] -= self.descent_step
            floor = moving & (tip[:, 2] <= 0.0)
            tip[floor, 2] = 0.0
            moving &= ~floor
        self.last_tip_height[active] = tip[active, 2]
        for i in torch.nonzero(active).flatten().tolist():
            k = int(touched[i])
            slots = torch.nonzero(self.letter_ids[i] == k).flatten()
            if k < 0 or len(slots) == 0:
                continue
            self._set_cup(torch.tensor([i]), tip[i : i + 1])
            self._attach(i, k)
            self.held[i] = int(slots[0])
            picked[i] = True
        lift = torch.nonzero(picked).flatten()
        tip[:, 2] = self.carry_height
        self._move_cup_with_letter(lift, tip[lift])
        home = torch.nonzero(active & ~picked).flatten()
        self._set_cup(home, torch.tensor(self.cup_home).expand(len(home), 3))
        return picked, active & ~picked, invalid

    def _place(self, xy: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        n = self.num_envs
        invalid = mask & (self.held < 0)
        active = mask & ~invalid
        if not bool(active.any()):
            return torch.zeros(n, dtype=torch.bool), invalid
        envs = torch.nonzero(active).flatten()
        self._wake_letters()
        # Lowest point of the held letter below the cup's tip (it hangs flat from the cup).
        drop = torch.zeros(n)
        drop[envs] = -self._held_in_cup(envs)[:, 2] + LETTER_THICKNESS / 2
        tip = torch.zeros(n, 3)
        tip[:, :2] = xy
        tip[:, 2] = self.approach_height + drop
        moving = active.clone()
        while bool(moving.any()):
            self._move_cup_with_letter(torch.nonzero(moving).flatten(), tip[moving])
            self.scene.step()
            sep, _ = self._cup_contacts(moving, held_body=True)
            reach = moving & (sep <= self.descent_step)
            tip[reach, 2] -= (sep[reach] - self.release_gap).clamp(min=0.0)
            moving &= ~reach
            tip[moving, 2] -= self.descent_step
            floor = moving & (tip[:, 2] - drop <= self.release_gap)
            tip[floor, 2] = drop[floor] + self.release_gap
            moving &= ~floor
        self._move_cup_with_letter(envs, tip[envs])
        self.last_tip_height[envs] = tip[envs, 2]
        for i in envs.tolist():
            self._release(i)
        self.held[envs] = -1
        self._set_cup(envs, torch.tensor(self.cup_home).expand(len(envs), 3))
        self._settle()
        return active, invalid

    def _settle(self, most: int | None = None) -> None:
        """Step physics until the letters rest (checked every 5 steps) or ``most`` steps
        (default ``settle_steps``) pass."""
        for step in range(self.settle_steps if most is None else most):
            self.scene.step()
            if step % 5 == 4:
                speed = torch.stack([a.linear_velocity.norm(dim=-1) for a in self.letters])
                spin = torch.stack([a.angular_velocity.norm(dim=-1) for a in self.letters])
                if float(speed.max()) < 0.01 and float(spin.max()) < 0.1:
                    break
