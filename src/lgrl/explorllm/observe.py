"""Turn the tabletop's raw observation into ExploRLLM's object-centric one (and back to actions).

Slots are the scene's letters, then its bowls. Per env and step the builder detects every object
(:mod:`lgrl.explorllm.perception`), crops the top-down RGB-D image around each detection, and
packs crops, detections, kinds, the interpreted command and the gripper state with
:class:`ObjectLayout`. The detections are kept: an action (primitive, slot, residual) acts at the
slot's *detected* position plus the residual times the crop radius, as in the paper. The
command comes from reading the instruction (:mod:`lgrl.explorllm.interpret`), not from the task.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from lgrl.explorllm.interpret import Interpreter, Move, SceneLabels, TemplateInterpreter
from lgrl.explorllm.layout import ObjectLayout, ObjectObservation
from lgrl.explorllm.perception import Detector, NoisyGroundTruthDetector, crop_around
from lgrl.explorllm.tabletop import CAMERA, LetterTabletopEnv

#: ManiSkill's depth images are in millimetres.
_MM = 1000.0


@dataclass
class Perceived:
    """One step's perception: the packed observation and what actions and code policies need."""

    flat: Tensor  # (B, obs_dim)
    detected: Tensor  # (B, M, 2) detected xy per slot
    crops: Tensor  # (B, M, 4, C, C)
    holding: Tensor  # (B,) bool
    held: Tensor  # (B,) slot of the held letter or -1
    command: Tensor  # (B, M) slot each slot goes into, or -1


class ObservationBuilder:
    """Detections, crops and packing for one :class:`LetterTabletopEnv`; see the module docstring."""

    def __init__(
        self,
        env: LetterTabletopEnv,
        crop_radius: float = 0.05,
        crop_pixels: int = 16,
        detector: Detector | None = None,
        seed: int = 0,
        interpreter: Interpreter | None = None,
    ):
        self.env = env
        self.num_letters, self.num_bowls = env.num_letters, env.num_bowls
        self.layout = ObjectLayout(env.num_letters + env.num_bowls, crop_pixels)
        self.crop_radius = crop_radius
        #: Noise of half the crop radius, so crops hold their object, off-centre.
        self.detector = detector or NoisyGroundTruthDetector(crop_radius / 2)
        self.generator = torch.Generator().manual_seed(seed)
        #: Reads the instruction into moves (offline: the two templates; or an LLM).
        self.interpreter: Interpreter = interpreter or TemplateInterpreter()
        self._readings: dict[tuple[str, SceneLabels], list[Move]] = {}
        # The camera is fixed for the env's life: read its height once.
        _, extrinsic = env.camera_matrices()
        rotation, translation = extrinsic[:, :, :3], extrinsic[:, :, 3]
        centre = -(rotation.transpose(1, 2) @ translation.unsqueeze(-1)).squeeze(-1)
        self.camera_height = float(centre[0, 2])

    def _world_to_pixel(self, xy: Tensor) -> Tensor:
        shape = xy.shape
        flat = xy.reshape(shape[0], -1, 2)
        return self.env.xy_to_pixel(flat).reshape(shape)

    def labels(self, env: int) -> SceneLabels:
        """The detector's labels of env ``env``'s objects (names and colours, per slot)."""
        u = self.env
        return SceneLabels(
            letters=tuple(u.letter_name(env, i) for i in range(self.num_letters)),
            letter_colors=tuple(u.color_name(c) for c in u.letter_colors[env]),
            bowl_colors=tuple(u.color_name(c) for c in u.bowl_colors[env]),
        )

    def command_slots(self) -> Tensor:
        """(B, M): for each slot, the slot the interpreted command puts it in (-1: none)."""
        b = self.env.num_envs
        out = torch.full((b, self.layout.max_objects), -1, dtype=torch.long)
        for env in range(b):
            key = (self.env.instruction(env), self.labels(env))
            if key not in self._readings:  # one reading per distinct instruction and scene
                self._readings[key] = self.interpreter.moves(*key)
            for letter, bowl in self._readings[key]:
                out[env, letter] = self.num_letters + bowl
        return out

    def perceive(self, obs: dict[str, Any]) -> Perceived:
        """Build the observation of ``obs`` (ManiSkill's rgb+depth dict for this env)."""
        extra = obs["extra"]
        b = extra["held"].shape[0]
        letters = extra["letter_states"].reshape(b, self.num_letters, 3)[..., :2]
        bowls = extra["bowl_xy"].reshape(b, self.num_bowls, 2)
        true_xy = torch.cat([letters, bowls], dim=1).float().cpu()
        detected = self.detector.detect(true_xy, self.generator)
        camera = obs["sensor_data"][CAMERA]
        rgb = camera["rgb"].float().cpu().permute(0, 3, 1, 2) / 255.0
        height = self.camera_height - camera["depth"].float().cpu().permute(0, 3, 1, 2) / _MM
        image = torch.cat([rgb, height.clamp(min=0.0)], dim=1)
        size = self.layout.crop_pixels
        crops = crop_around(image, detected, self.crop_radius, size, self._world_to_pixel)
        m = self.layout.max_objects
        kinds = torch.zeros(b, m, 2)
        kinds[:, : self.num_letters, 0] = 1.0
        kinds[:, self.num_letters :, 1] = 1.0
        command = self.command_slots()
        onehot = torch.zeros(b, m, m)
        has = command >= 0
        onehot[has.nonzero(as_tuple=True) + (command[has],)] = 1.0
        held = extra["held"].reshape(b).long().cpu()
        holding = held >= 0
        packed = ObjectObservation(
            crops=crops,
            positions=detected,
            kinds=kinds,
            command=onehot,
            valid=torch.ones(b, m, dtype=torch.bool),
            gripper=holding.float().unsqueeze(-1),
            held=torch.nn.functional.one_hot(held.clamp(min=0), m).float()
            * holding.float().unsqueeze(-1),
        )
        return Perceived(self.layout.pack(packed), detected, crops, holding, held, command)

    def to_env_action(self, perceived: Perceived, discrete: Tensor, residual: Tensor) -> Tensor:
        """(B,) discrete (primitive * M + slot) and (B, 2) residual -> the env's (B, 3) (k, x, y)."""
        primitive, slot = self.layout.split_action(discrete)
        rows = torch.arange(len(discrete))
        xy = perceived.detected[rows, slot] + residual.clamp(-1, 1) * self.crop_radius
        return torch.cat([primitive.float().unsqueeze(-1), xy], dim=-1)
