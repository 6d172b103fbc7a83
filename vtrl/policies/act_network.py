"""The ACT network: CVAE encoder, observation encoder (with gated cross-attention), action decoder.

Works on normalised inputs only; normalisation, action queues and ensembling live in
``act_policy.ACTPolicy``. Layout (Zhao et al. 2023; LeRobot ``modeling_act.py``):

    CVAE encoder (training only): [CLS, proprio, a_1..a_K] -> (mu, log sigma^2) of z
    observation encoder:          [z, proprio, RGB tokens (, tactile tokens)] -> 4 self-attention layers,
                                  gated cross-attention to the VT-MUSE memory after layers 1 and 3
                                  (``act-vt-muse`` only)
    action decoder:               K learned queries cross-attend the encoder output -> K actions

Every attention adds positional embeddings to queries and keys (DETR style), layers are post-norm.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from vtrl.policies.act_config import ACTConfig
from vtrl.policies.gated_cross_attention import GatedCrossAttention, MemoryAdapter


def sinusoidal_positions_1d(n: int, d: int) -> Tensor:
    """Fixed sinusoidal table (n, d) (Vaswani et al.), as ACT's CVAE encoder uses."""
    position = torch.arange(n, dtype=torch.float32)[:, None]  # (n, 1)
    frequency = torch.exp(torch.arange(0, d, 2, dtype=torch.float32) * (-math.log(10000.0) / d))  # (d/2,)
    table = torch.zeros(n, d)
    table[:, 0::2] = torch.sin(position * frequency)
    table[:, 1::2] = torch.cos(position * frequency)
    return table


def sinusoidal_positions_2d(height: int, width: int, d: int) -> Tensor:
    """Fixed 2D sinusoidal table (height * width, d), row-major, DETR style: the first half of the
    channels encodes y, the second half x, coordinates normalised to (0, 2 pi]."""
    half = d // 2
    y = torch.arange(1, height + 1, dtype=torch.float32) / height * 2 * math.pi  # (H,)
    x = torch.arange(1, width + 1, dtype=torch.float32) / width * 2 * math.pi  # (W,)
    frequency = 10000.0 ** (2 * (torch.arange(half) // 2) / half)  # (D/2,)
    y_embed = y[:, None] / frequency  # (H, D/2)
    x_embed = x[:, None] / frequency  # (W, D/2)
    y_embed = torch.stack((y_embed[:, 0::2].sin(), y_embed[:, 1::2].cos()), dim=-1).flatten(1)  # (H, D/2)
    x_embed = torch.stack((x_embed[:, 0::2].sin(), x_embed[:, 1::2].cos()), dim=-1).flatten(1)  # (W, D/2)
    table = torch.cat(
        (y_embed[:, None, :].expand(height, width, half), x_embed[None, :, :].expand(height, width, half)), dim=-1
    )  # (H, W, D)
    return table.reshape(height * width, d)


class ConvBackbone(nn.Module):
    """Small CNN (B, 3, H, W), standardised images -> feature map (B, C, H / 2^n, W / 2^n); each stage is a
    stride-2 3x3 convolution and a 3x3 convolution, each followed by GroupNorm and ReLU."""

    def __init__(self, channels: tuple[int, ...], groups: int):
        super().__init__()
        layers: list[nn.Module] = []
        previous = 3
        for width in channels:
            layers += [
                nn.Conv2d(previous, width, 3, stride=2, padding=1),
                nn.GroupNorm(groups, width),
                nn.ReLU(),
                nn.Conv2d(width, width, 3, padding=1),
                nn.GroupNorm(groups, width),
                nn.ReLU(),
            ]
            previous = width
        self.net = nn.Sequential(*layers)
        self.out_channels = previous

    def forward(self, image: Tensor) -> Tensor:
        return self.net(image)


def _activation(name: str):
    return F.relu if name == "relu" else F.gelu


class EncoderLayer(nn.Module):
    """Post-norm self-attention + feed-forward layer; positions added to queries and keys."""

    def __init__(self, config: ACTConfig):
        super().__init__()
        d = config.d_model
        self.self_attention = nn.MultiheadAttention(d, config.n_heads, dropout=config.dropout, batch_first=True)
        self.linear1 = nn.Linear(d, config.dim_feedforward)
        self.linear2 = nn.Linear(config.dim_feedforward, d)
        self.norm1 = nn.LayerNorm(d)
        self.norm2 = nn.LayerNorm(d)
        self.dropout = nn.Dropout(config.dropout)
        self.dropout1 = nn.Dropout(config.dropout)
        self.dropout2 = nn.Dropout(config.dropout)
        self.activation = _activation(config.feedforward_activation)

    def forward(self, x: Tensor, pos: Tensor, key_padding_mask: Tensor | None = None) -> Tensor:
        # x: (B, S, D), pos: (1 or B, S, D), key_padding_mask: (B, S) True = ignore
        q = k = x + pos
        x = self.norm1(
            x + self.dropout1(self.self_attention(q, k, x, key_padding_mask=key_padding_mask, need_weights=False)[0])
        )
        x = self.norm2(x + self.dropout2(self.linear2(self.dropout(self.activation(self.linear1(x))))))
        return x  # (B, S, D)


class DecoderLayer(nn.Module):
    """Post-norm self-attention over the action queries, cross-attention to the encoder, feed-forward."""

    def __init__(self, config: ACTConfig):
        super().__init__()
        d = config.d_model
        self.self_attention = nn.MultiheadAttention(d, config.n_heads, dropout=config.dropout, batch_first=True)
        self.cross_attention = nn.MultiheadAttention(d, config.n_heads, dropout=config.dropout, batch_first=True)
        self.linear1 = nn.Linear(d, config.dim_feedforward)
        self.linear2 = nn.Linear(config.dim_feedforward, d)
        self.norm1 = nn.LayerNorm(d)
        self.norm2 = nn.LayerNorm(d)
        self.norm3 = nn.LayerNorm(d)
        self.dropout = nn.Dropout(config.dropout)
        self.dropout1 = nn.Dropout(config.dropout)
        self.dropout2 = nn.Dropout(config.dropout)
        self.dropout3 = nn.Dropout(config.dropout)
        self.activation = _activation(config.feedforward_activation)

    def forward(self, x: Tensor, pos: Tensor, memory: Tensor, memory_pos: Tensor) -> Tensor:
        # x: (B, K, D) queries, pos: (1, K, D), memory: (B, S, D), memory_pos: (1, S, D)
        q = k = x + pos
        x = self.norm1(x + self.dropout1(self.self_attention(q, k, x, need_weights=False)[0]))
        read = self.cross_attention(x + pos, memory + memory_pos, memory, need_weights=False)[0]  # (B, K, D)
        x = self.norm2(x + self.dropout2(read))
        x = self.norm3(x + self.dropout3(self.linear2(self.dropout(self.activation(self.linear1(x))))))
        return x  # (B, K, D)


class ACTNetwork(nn.Module):
    """The ACT network over normalised inputs (see the module docstring for the layout)."""

    def __init__(self, config: ACTConfig):
        super().__init__()
        self.config = config
        d = config.d_model

        # CVAE encoder: [CLS, proprio, a_1..a_K] with fixed sinusoidal positions.
        if config.use_vae:
            self.vae_cls = nn.Embedding(1, d)
            self.vae_proprio_in = nn.Linear(config.proprio_dim, d)
            self.vae_action_in = nn.Linear(config.action_dim, d)
            self.vae_layers = nn.ModuleList(EncoderLayer(config) for _ in range(config.n_vae_encoder_layers))
            self.vae_latent_out = nn.Linear(d, 2 * config.latent_dim)  # -> (mu, log sigma^2)
            self.register_buffer(
                "vae_pos", sinusoidal_positions_1d(2 + config.chunk_size, d)[None], persistent=False
            )  # (1, 2 + K, D)

        # Observation encoder: [z, proprio] with learned positions, image tokens with 2D sinusoidal
        # positions plus a learned per-source embedding (the RGB and tactile maps share coordinates).
        self.latent_in = nn.Linear(config.latent_dim, d)
        self.proprio_in = nn.Linear(config.proprio_dim, d)
        self.token_pos = nn.Embedding(2, d)
        self.rgb_backbone = ConvBackbone(config.backbone_channels, config.backbone_groups)
        self.rgb_proj = nn.Conv2d(self.rgb_backbone.out_channels, d, 1)
        n_sources = 1
        if config.uses_tactile:
            self.tactile_backbone = ConvBackbone(config.backbone_channels, config.backbone_groups)
            self.tactile_proj = nn.Conv2d(self.tactile_backbone.out_channels, d, 1)
            n_sources = 2
        self.source_pos = nn.Embedding(n_sources, d)
        self.encoder_layers = nn.ModuleList(EncoderLayer(config) for _ in range(config.n_encoder_layers))
        if config.uses_vt_memory:
            self.memory_adapter = MemoryAdapter(config.vt_feature_dim, d, config.n_memory_tokens)
            self.gated_cross_attention = nn.ModuleDict(
                {
                    str(layer): GatedCrossAttention(d, config.n_heads, config.dropout, config.gate_init)
                    for layer in config.cross_attention_after_layers
                }
            )

        # Action decoder: K learned queries (zero content, learned positions).
        self.query_pos = nn.Embedding(config.chunk_size, d)
        self.decoder_layers = nn.ModuleList(DecoderLayer(config) for _ in range(config.n_decoder_layers))
        self.decoder_norm = nn.LayerNorm(d)
        self.action_out = nn.Linear(d, config.action_dim)

        self._reset_transformer_parameters()

    def _reset_transformer_parameters(self) -> None:
        """Xavier-uniform weights in the attention and feed-forward layers, as ACT initialises them."""
        layers = [*self.encoder_layers, *self.decoder_layers]
        if self.config.use_vae:
            layers += list(self.vae_layers)
        for layer in layers:
            for p in layer.parameters():
                if p.dim() > 1:
                    nn.init.xavier_uniform_(p)

    def encode_action_chunk(self, proprio: Tensor, action: Tensor, action_is_pad: Tensor) -> tuple[Tensor, Tensor]:
        """CVAE posterior q(z | proprio, a_1..a_K) -> (mu, log sigma^2), each (B, latent_dim)."""
        batch = proprio.shape[0]
        cls = self.vae_cls.weight.expand(batch, 1, -1)  # (B, 1, D)
        tokens = torch.cat(
            (cls, self.vae_proprio_in(proprio)[:, None], self.vae_action_in(action)), dim=1
        )  # (B, 2 + K, D)
        not_padded = torch.zeros(batch, 2, dtype=torch.bool, device=proprio.device)
        key_padding_mask = torch.cat((not_padded, action_is_pad), dim=1)  # (B, 2 + K)
        for layer in self.vae_layers:
            tokens = layer(tokens, self.vae_pos, key_padding_mask)
        mu, log_sigma_x2 = self.vae_latent_out(tokens[:, 0]).chunk(2, dim=-1)  # (B, latent) each
        return mu, log_sigma_x2

    def image_tokens(self, inputs: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """Image tokens (B, N, D) and their positions (1, N, D): RGB, then both tactile images side by side."""
        d = self.config.d_model
        features = self.rgb_proj(self.rgb_backbone(inputs["rgb"]))  # (B, D, h, w)
        tokens = [features.flatten(2).transpose(1, 2)]  # (B, h*w, D)
        h, w = features.shape[-2:]
        pos = [sinusoidal_positions_2d(h, w, d).to(features) + self.source_pos.weight[0]]  # (h*w, D)
        if self.config.uses_tactile:
            tactile = self.tactile_map(inputs)  # (B, D, ht, 2 wt)
            tokens.append(tactile.flatten(2).transpose(1, 2))  # (B, ht * 2wt, D)
            ht, wt2 = tactile.shape[-2:]
            pos.append(sinusoidal_positions_2d(ht, wt2, d).to(tactile) + self.source_pos.weight[1])
        return torch.cat(tokens, dim=1), torch.cat(pos, dim=0)[None]

    def tactile_map(self, inputs: dict[str, Tensor]) -> Tensor:
        """The tactile tokens as a map (B, D, ht, 2 wt): both pads' feature maps side by side, left first."""
        batch = inputs["tactile_left"].shape[0]
        both = torch.cat((inputs["tactile_left"], inputs["tactile_right"]), dim=0)  # (2B, 3, Ht, Wt)
        tactile = self.tactile_proj(self.tactile_backbone(both))  # (2B, D, ht, wt)
        return torch.cat((tactile[:batch], tactile[batch:]), dim=-1)  # (B, D, ht, 2 wt)

    def forward(
        self,
        inputs: dict[str, Tensor],
        action: Tensor | None = None,
        action_is_pad: Tensor | None = None,
    ) -> tuple[Tensor, tuple[Tensor, Tensor] | None]:
        """Normalised inputs -> normalised action chunk (B, K, A) and, in training mode with ``action``
        given and the CVAE on, the posterior (mu, log sigma^2). Otherwise z = 0: ACT's inference, and in
        ``eval()`` mode a validation loss measures the policy that will act (LeRobot does the same)."""
        proprio = inputs["proprio"]  # (B, P)
        batch = proprio.shape[0]
        posterior = None
        if self.config.use_vae and action is not None and self.training:
            mu, log_sigma_x2 = self.encode_action_chunk(proprio, action, action_is_pad)
            z = mu + torch.exp(0.5 * log_sigma_x2) * torch.randn_like(mu)  # (B, latent)
            posterior = (mu, log_sigma_x2)
        else:
            z = proprio.new_zeros(batch, self.config.latent_dim)  # (B, latent)

        image_tokens, image_pos = self.image_tokens(inputs)  # (B, N, D), (1, N, D)
        tokens = torch.cat(
            (self.latent_in(z)[:, None], self.proprio_in(proprio)[:, None], image_tokens), dim=1
        )  # (B, 2 + N, D)
        pos = torch.cat((self.token_pos.weight[None], image_pos), dim=1)  # (1, 2 + N, D)

        memory = self.memory_adapter(inputs["vt_feature"]) if self.config.uses_vt_memory else None  # (B, M, D)
        for index, layer in enumerate(self.encoder_layers, start=1):
            tokens = layer(tokens, pos)
            if memory is not None and str(index) in self.gated_cross_attention:
                tokens = self.gated_cross_attention[str(index)](tokens, pos, memory)

        queries = tokens.new_zeros(batch, self.config.chunk_size, self.config.d_model)  # (B, K, D)
        query_pos = self.query_pos.weight[None]  # (1, K, D)
        for layer in self.decoder_layers:
            queries = layer(queries, query_pos, tokens, pos)
        return self.action_out(self.decoder_norm(queries)), posterior  # (B, K, A)
