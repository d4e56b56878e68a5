"""TOCH's network (CPU-sized): a spatio-temporal autoencoder of the correspondence field.

(``input_skip``, our addition: the decoder also sees each point's input field, so it learns
a correction of the flat hand's field rather than the field from the latent alone.)
Encoder: point blocks over each frame's object points (input per point: xyz / object radius,
mask, corr 3, dist x10, normal 3 = 11), max-pooled to a frame feature, a bidirectional GRU
over the window's frames, a linear map to a small latent per frame. Decoder: a bidirectional
GRU over the latents, broadcast to every point (with its xyz and normal), point blocks, heads:
mask logit, corr (3, normalized template space), dist x10 (1).
(``residual``, ours too: at points where the flat hand's input field has a hit, the corr and
dist heads are offsets from its corr and dist; the heads start at zero, so the untrained
network returns the input's correspondences, a far better start than their mean.)
"""

from __future__ import annotations

import torch
from torch import nn


class PointBlock(nn.Module):
    """Shared per-point linear layer, max-pool over the points of each frame, the global
    feature concatenated back, a second linear layer, residual, LayerNorm.
    (..., P, c_in) -> (..., P, c_out)."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.local = nn.Linear(c_in, c_out)
        self.mix = nn.Linear(2 * c_out, c_out)
        self.skip = nn.Linear(c_in, c_out) if c_in != c_out else nn.Identity()
        self.norm = nn.LayerNorm(c_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.local(x))
        g = h.amax(-2, keepdim=True).expand_as(h)
        return self.norm(self.skip(x) + torch.relu(self.mix(torch.cat([h, g], -1))))


class TochNet(nn.Module):
    """x (B,T,P,in_channels) input field with point geometry (11 channels, then e.g. the
    point and normal in the wrist's frame), geom (B,P,6) xyz / radius + normal -> (B,T,P,5):
    mask logit, corr (3), dist x10."""

    def __init__(self, in_channels: int = 11, enc_widths: tuple[int, ...] = (32, 64, 128), gru_hidden: int = 128,
                 latent: int = 32, dec_hidden: int = 64, dec_widths: tuple[int, ...] = (64, 32),
                 input_skip: bool = False, residual: bool = False) -> None:
        super().__init__()
        self.config = {"in_channels": in_channels, "enc_widths": list(enc_widths), "gru_hidden": gru_hidden,
                       "latent": latent, "dec_hidden": dec_hidden, "dec_widths": list(dec_widths),
                       "input_skip": input_skip, "residual": residual}
        self.input_skip, self.residual = input_skip, residual
        widths = [in_channels, *enc_widths]
        self.enc_points = nn.Sequential(*[PointBlock(a, b) for a, b in zip(widths[:-1], widths[1:])])
        self.enc_gru = nn.GRU(enc_widths[-1], gru_hidden, batch_first=True, bidirectional=True)
        self.to_latent = nn.Linear(2 * gru_hidden, latent)
        self.dec_gru = nn.GRU(latent, dec_hidden, batch_first=True, bidirectional=True)
        self.extra = in_channels - 11   # channels after the 11 (e.g. the point in the wrist's frame): decoder input too
        widths = [2 * dec_hidden + 6 + (5 if input_skip else 0) + self.extra, *dec_widths]
        self.dec_points = nn.Sequential(*[PointBlock(a, b) for a, b in zip(widths[:-1], widths[1:])])
        self.head = nn.Linear(dec_widths[-1], 5)
        if residual:
            nn.init.zeros_(self.head.weight)
            nn.init.zeros_(self.head.bias)
        self.register_buffer("mean_pose", torch.zeros(45))   # the fit's start and prior (set by training)
        self.register_buffer("mean_betas", torch.zeros(10))  # the fit's hand shape (set by training)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """(B,T,P,11) -> latent (B,T,latent)."""
        frame = self.enc_points(x).amax(-2)
        return self.to_latent(self.enc_gru(frame)[0])

    def decode(self, z: torch.Tensor, geom: torch.Tensor, field: torch.Tensor | None = None,
               extra: torch.Tensor | None = None) -> torch.Tensor:
        """latent (B,T,L), geom (B,P,6), with input_skip the input field (B,T,P,5) (mask, corr 3,
        dist x10), extra (B,T,P,in_channels-11) the input's channels after the 11 -> (B,T,P,5)."""
        h = self.dec_gru(z)[0]                                              # (B,T,2H)
        b, t, p = z.shape[0], z.shape[1], geom.shape[1]
        parts = [h[:, :, None].expand(b, t, p, h.shape[-1]), geom[:, None].expand(b, t, p, 6)]
        if self.input_skip:
            parts.append(field)
        if self.extra:
            parts.append(extra)
        return self.head(self.dec_points(torch.cat(parts, -1)))

    def forward(self, x: torch.Tensor, geom: torch.Tensor) -> torch.Tensor:
        out = self.decode(self.encode(x), geom, x[..., 3:8] if self.input_skip else None, x[..., 11:])
        if self.residual:   # x[..., 3] input mask, 4:7 input corr, 7 input dist x10
            out = torch.cat([out[..., :1], out[..., 1:] + x[..., 4:8] * x[..., 3:4]], -1)
        return out


def build(config: dict) -> TochNet:
    c = dict(config)
    c["enc_widths"], c["dec_widths"] = tuple(c["enc_widths"]), tuple(c["dec_widths"])
    return TochNet(**c)


def field_loss(out: torch.Tensor, target: torch.Tensor, pos_weight: float = 6.0, w_corr: float = 20.0,
               w_dist: float = 5.0) -> torch.Tensor:
    """TOCH's loss. out (B,T,P,5): mask logit, corr 3, dist x10; target (B,T,P,5): mask, dist
    (m), corr 3. BCE-with-logits on the mask + w_corr MSE(corr on the true-mask points) +
    w_dist contact-weighted MSE on 10 dist (weights softmax(-|10 d|) over each frame's points)."""
    mask, dist, corr = target[..., 0], 10 * target[..., 1], target[..., 2:]
    bce = nn.functional.binary_cross_entropy_with_logits(out[..., 0], mask,
                                                         pos_weight=out.new_tensor(pos_weight))
    m = mask[..., None]
    l_corr = ((out[..., 1:4] - corr) ** 2 * m).sum() / (3 * m.sum()).clamp(min=1)
    w = torch.softmax(-dist.abs().masked_fill(mask < 0.5, float("inf")), -1)
    w = torch.nan_to_num(w) * mask                                          # frames without contact: 0
    frames = (mask.sum(-1) > 0).sum().clamp(min=1)
    l_dist = ((out[..., 4] - dist) ** 2 * w).sum() / frames
    return bce + w_corr * l_corr + w_dist * l_dist
