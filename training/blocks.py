"""Transformer blocks of LC-MAPF: differential attention, SwiGLU and the residual block.

Every attention layer has `heads` heads of `head_dim` whatever the width of the stream it reads
and writes (the paper model: 3 x 64 = 192 inside, on 192- and 96-wide streams). Masks are
boolean `[batch, keys]`, True where a key may be attended to; every query needs one such key.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from training.config import HEAD_NORMS

EPS = 1e-5  # of every norm
# Queries x keys up to which a CPU computes the attention maps as plain tensors: the latent
# bottleneck and the decoder (32 x 256, 45 x 45 in the paper model), not the encoder (256 x 256).
CPU_SCORES_WRITTEN_OUT = 128 * 128


class RMSNorm(nn.RMSNorm):
    """RMSNorm that runs in its input's dtype, so bf16 autocast keeps the fused kernel."""

    def __init__(self, width: int) -> None:
        super().__init__(width, eps=EPS)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.rms_norm(x, self.normalized_shape, self.weight.to(x.dtype), self.eps)


class DifferentialAttention(nn.Module):
    """Two softmax maps that share V, subtracted: `A1 V - softplus(lambda_h) A2 V` (Diff Transformer).

    Self-attention (no `context_width`) projects q1, q2, k1, k2 and v in one matmul; attending
    to a context of another width, the queries and the keys/values take one each. Queries and
    keys get an RMSNorm per map whose weight its heads share (QK-norm); the difference is
    normalised per head (`HeadNorm`), then projected to the output width.
    """

    def __init__(self, query_width: int, heads: int, head_dim: int, lambda_init: float,
                 context_width: int | None = None, head_norm: str = "token") -> None:
        super().__init__()
        self.heads, self.head_dim = heads, head_dim
        inner = heads * head_dim
        own = context_width is None
        self.qkv = nn.Linear(query_width, 5 * inner, bias=False) if own else None  # q1, q2, k1, k2, v
        self.query = None if own else nn.Linear(query_width, 2 * inner, bias=False)  # q1, q2
        self.key_value = None if own else nn.Linear(context_width, 3 * inner, bias=False)  # k1, k2, v
        # 1-D like every norm weight, so the optimizer's parameter groups leave them undecayed.
        self.qk_norm = nn.Parameter(torch.ones(4 * head_dim))  # RMSNorm weights of q1, q2, k1, k2
        self.lambdas = nn.Parameter(torch.full((heads,), float(lambda_init)))
        self.head_norm = HeadNorm(heads, head_dim, head_norm)
        self.out = nn.Linear(inner, query_width, bias=False)

    def forward(self, x: torch.Tensor, context: torch.Tensor, key_mask: torch.Tensor | None) -> torch.Tensor:
        if self.qkv is not None:
            q, k, v = self._heads(self.qkv(x), 5).split([2, 2, 1], dim=1)
        else:
            q = self._heads(self.query(x), 2)
            k, v = self._heads(self.key_value(context), 3).split([2, 1], dim=1)
        norms = self.qk_norm.to(x.dtype).view(2, 2, 1, 1, self.head_dim)  # [q|k, map, head, token, d]
        q = F.rms_norm(q, (self.head_dim,), eps=EPS) * norms[0]
        k = F.rms_norm(k, (self.head_dim,), eps=EPS) * norms[1]
        mask = None if key_mask is None else key_mask[:, None, None, :]
        lambdas = F.softplus(self.lambdas).to(q.dtype)[:, None, None]
        if q.device.type == "cpu" and q.shape[-2] * k.shape[-2] <= CPU_SCORES_WRITTEN_OUT:
            # Small maps: written out they beat the CPU's flash kernel, which pads short inputs
            # to its blocks (3-6x on the decoder's 45 tokens, docs/benchmarks/train.md), and one
            # value product serves both maps.
            scores = q @ k.transpose(-1, -2) * self.head_dim**-0.5  # [B, 2, H, T, S]
            if mask is not None:
                scores = scores.masked_fill(~mask[:, None], float("-inf"))
            first, second = scores.softmax(dim=-1).unbind(1)
            y = (first - lambdas * second) @ v[:, 0]
        else:
            first, second = (F.scaled_dot_product_attention(q[:, i], k[:, i], v[:, 0], attn_mask=mask) for i in (0, 1))
            y = first - lambdas * second  # [B, H, T, d]
        return self.out(self.head_norm(y.transpose(1, 2)).flatten(2))

    def _heads(self, projected: torch.Tensor, parts: int) -> torch.Tensor:
        """[B, T, parts * H * d] -> [B, parts, H, T, d]."""
        return projected.unflatten(-1, (parts, self.heads, self.head_dim)).permute(0, 2, 3, 1, 4)

    def _load_from_state_dict(self, state_dict: dict, prefix: str, *args, **kwargs) -> None:
        # Checkpoints written before the fused layout (2026-12-16) keep four QK-norm modules and,
        # in self-attention, two projections: join them.
        old_norms = [f"{prefix}{name}_norms.{i}.weight" for name in ("query", "key") for i in (0, 1)]
        if old_norms[0] in state_dict:
            state_dict[f"{prefix}qk_norm"] = torch.cat([state_dict.pop(key) for key in old_norms])
        if self.qkv is not None and f"{prefix}query.weight" in state_dict:
            parts = [state_dict.pop(f"{prefix}{name}.weight") for name in ("query", "key_value")]
            state_dict[f"{prefix}qkv.weight"] = torch.cat(parts)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


class HeadNorm(nn.Module):
    """`nn.GroupNorm(heads, heads * head_dim)` with one group per head, on `[B, T, heads, head_dim]`,
    its statistics taken over

    - `token`: each token's head channels on their own (the Differential Transformer's
      per-token normalisation: masked or unrelated tokens never enter the statistics); a
      LayerNorm over the head's channels, one fused kernel;
    - `sequence`: the head's channels of every token of the sequence, pads and empty slots
      included: what the LC-MAPF authors' code computes (GroupNorm on `[B, channels, T]`).

    Then the per-channel scale and shift."""

    def __init__(self, heads: int, head_dim: int, mode: str = "token") -> None:
        super().__init__()
        if mode not in HEAD_NORMS:
            raise ValueError(f"head norm must be one of {', '.join(HEAD_NORMS)}, got {mode!r}")
        self.mode = mode
        self.weight = nn.Parameter(torch.ones(heads * head_dim))
        self.bias = nn.Parameter(torch.zeros(heads * head_dim))

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        shape = y.shape[-2:]
        if self.mode == "sequence":
            channels_first = y.flatten(2).transpose(1, 2)  # [B, heads * head_dim, T]
            normed = F.group_norm(channels_first, shape[0], self.weight.to(y.dtype), self.bias.to(y.dtype), EPS)
            return normed.transpose(1, 2).unflatten(-1, shape)
        y = F.layer_norm(y, shape[-1:], eps=EPS)
        return y * self.weight.to(y.dtype).view(shape) + self.bias.to(y.dtype).view(shape)


class SwiGLU(nn.Module):
    """`down(a * silu(b))` with `[a, b] = up(x)`, hidden width `ratio * width`."""

    def __init__(self, width: int, ratio: int) -> None:
        super().__init__()
        self.up = nn.Linear(width, 2 * ratio * width, bias=False)
        self.down = nn.Linear(ratio * width, width, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        value, gate = self.up(x).chunk(2, dim=-1)
        return self.down(value * F.silu(gate))


class Block(nn.Module):
    """Attention then SwiGLU, each a residual branch normalised before and after:
    `x = x + norm(attn(norm(x)))`, `x = x + norm(mlp(norm(x)))`.

    Self-attention when built without `context_width`; otherwise the queries (this stream) attend
    to a context of another width, which gets its own RMSNorm.
    """

    def __init__(self, width: int, heads: int, head_dim: int, mlp_ratio: int, lambda_init: float,
                 context_width: int | None = None, head_norm: str = "token") -> None:
        super().__init__()
        self.attn_in_norm = RMSNorm(width)
        self.context_norm = None if context_width is None else RMSNorm(context_width)
        self.attn = DifferentialAttention(width, heads, head_dim, lambda_init, context_width, head_norm)
        self.attn_out_norm = RMSNorm(width)
        self.mlp_in_norm = RMSNorm(width)
        self.mlp = SwiGLU(width, mlp_ratio)
        self.mlp_out_norm = RMSNorm(width)

    def forward(self, x: torch.Tensor, key_mask: torch.Tensor | None,
                context: torch.Tensor | None = None) -> torch.Tensor:
        h = self.attn_in_norm(x)
        context = h if self.context_norm is None else self.context_norm(context)
        x = x + self.attn_out_norm(self.attn(h, context, key_mask))
        return x + self.mlp_out_norm(self.mlp(self.mlp_in_norm(x)))
