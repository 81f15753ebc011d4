"""ExploRLLM's object-centric network: a CNN per crop, self-attention over objects, MLP heads.

The trunk turns each object slot (crop + detected position + kind + command flags + gripper state)
into a token and lets tokens attend to each other, so a head reading the O's token also knows
where the red bowl is. The command names slots by index, so each token also carries its own index
and the command's column (what goes into this slot) as well as its row (where this slot goes):
attention alone is blind to order, and without them a bowl could not tell that it is the one the
command names. Heads act per token: the actor gives, for each primitive on each slot, a
logit and a Gaussian over the residual xy; a critic scores (token, primitive, residual).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lgrl.explorllm.layout import KINDS, PRIMITIVES, ObjectLayout

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class CropEncoder(nn.Module):
    """Two strided convolutions over a 4-channel RGB-D crop, then a linear map."""

    def __init__(self, layout: ObjectLayout, features: int):
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(layout.channels, 16, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            probe = torch.zeros(1, layout.channels, layout.crop_pixels, layout.crop_pixels)
            flat = int(self.conv(probe).shape[-1])
        self.out = nn.Linear(flat, features)

    def forward(self, crops: Tensor) -> Tensor:
        return torch.relu(self.out(self.conv(crops)))


class ObjectTrunk(nn.Module):
    """(B, obs_dim) -> per-slot embeddings (B, M, d) and the validity mask (B, M)."""

    def __init__(self, layout: ObjectLayout, width: int = 64, heads: int = 4):
        super().__init__()
        self.layout = layout
        self.crop = CropEncoder(layout, width)
        # position, kind, identity, command row and column, held flag, gripper
        extra = 2 + len(KINDS) + 3 * layout.max_objects + 2
        self.token = nn.Sequential(nn.Linear(width + extra, width), nn.ReLU())
        self.attention = nn.MultiheadAttention(width, heads, batch_first=True)
        self.norm = nn.LayerNorm(width)
        self.width = width

    def forward(self, flat: Tensor) -> tuple[Tensor, Tensor]:
        obs = self.layout.unpack(flat)
        batch, m = obs.valid.shape
        crop_features = self.crop(obs.crops.reshape(batch * m, *obs.crops.shape[2:]))
        gripper = obs.gripper.unsqueeze(1).expand(batch, m, 1)
        identity = torch.eye(m, device=flat.device).expand(batch, m, m)
        tokens = self.token(
            torch.cat(
                [
                    crop_features.reshape(batch, m, -1),
                    obs.positions,
                    obs.kinds,
                    identity,
                    obs.command,
                    obs.command.transpose(1, 2),
                    obs.held.unsqueeze(-1),
                    gripper,
                ],
                dim=-1,
            )
        )
        # Padding slots neither attend nor are attended to; a scene has at least one object.
        attended, _ = self.attention(tokens, tokens, tokens, key_padding_mask=~obs.valid)
        return self.norm(tokens + attended), obs.valid


def _mlp(inputs: int, hidden: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
        nn.Linear(hidden, outputs),
    )  # fmt: skip


class PolicyHead(nn.Module):
    """Per slot and primitive: a logit, and mean / log-std of the (pre-tanh) residual."""

    def __init__(self, width: int, hidden: int = 128):
        super().__init__()
        self.net = _mlp(width, hidden, len(PRIMITIVES) * 5)

    def forward(self, tokens: Tensor, valid: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Logits (B, K, M) with padding at -inf, means and log-stds (B, K, M, 2)."""
        batch, m, _ = tokens.shape
        out = self.net(tokens).reshape(batch, m, len(PRIMITIVES), 5).transpose(1, 2)
        logits = out[..., 0].masked_fill(~valid.unsqueeze(1), -torch.inf)
        log_std = out[..., 3:5].clamp(LOG_STD_MIN, LOG_STD_MAX)
        return logits, out[..., 1:3], log_std


class QHead(nn.Module):
    """Q(token, primitive, residual) for every slot and primitive at once: (B, K, M)."""

    def __init__(self, width: int, hidden: int = 128):
        super().__init__()
        self.net = _mlp(width + len(PRIMITIVES) + 2, hidden, 1)

    def forward(self, tokens: Tensor, residual: Tensor) -> Tensor:
        """``residual`` (B, K, M, 2): the residual each (primitive, slot) would take."""
        batch, m, width = tokens.shape
        k = len(PRIMITIVES)
        per = tokens.unsqueeze(1).expand(batch, k, m, width)
        onehot = torch.eye(k, device=tokens.device).reshape(1, k, 1, k).expand(batch, k, m, k)
        q: Tensor = self.net(torch.cat([per, onehot, residual], dim=-1))
        return q.squeeze(-1)


class ObjectCritic(nn.Module):
    """The shared trunk with twin Q heads (SAC's clipped double Q)."""

    def __init__(self, layout: ObjectLayout, width: int = 64, num_q: int = 2):
        super().__init__()
        self.trunk = ObjectTrunk(layout, width)
        self.heads = nn.ModuleList(QHead(width) for _ in range(num_q))

    def forward(self, flat: Tensor, residual: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(num_q, B, K, M) values, the tokens and the validity mask."""
        tokens, valid = self.trunk(flat)
        return torch.stack([head(tokens, residual) for head in self.heads]), tokens, valid
