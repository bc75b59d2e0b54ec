"""LC-MAPF: a per-agent observation encoder plus rounds of local message passing.

Input is a batch of agent rows (docs/design.md 6, `storage.collate`): `obs [R, 256]` tokens,
`adj [R, 13]` the rows each agent hears from (itself first, -1 = empty slot). Rows of different
samples never reference each other, so a batch needs no agent padding.

    obs --encoder--> z_u [32 latents x 96]                    (once per agent and step)
    round 1:  h_u = decoder(z_u, m^0 from every slot)         (no neighbour information yet)
    round r:  m_v = message_head(h_v);  h_u = decoder(z_u, {m_v : v in adj[u]})   r = 2..R
    logits_u = action_head(h_u after round R)

`rounds = R` is the paper's R_comm: R decoder passes, the first hearing the learnable m^0 (a
vector shared by all agents), so information travels up to R - 1 hops along the adjacency and
with R = 1 an agent's logits depend on its own observation only.

The LC-MAPF authors' code differs from the paper's text in a few places; each is a `ModelConfig`
option with the text as the default (docs/training.md, the options table): `head_norm`
(blocks.HeadNorm), `empty_slot` (what an empty neighbour slot carries), `init` and
`future_heads` (extra action heads for the expert's next actions, trained by
`loss.future_actions`).
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from mapf.grid import NUM_ACTIONS
from tokenizer.vocab import SLOT_TOKENS, WINDOW_CELLS
from training.blocks import Block, RMSNorm
from training.config import ModelConfig

# An observation is the 11x11 window's WINDOW_TOKENS, then num_slots agent slots of SLOT_TOKENS each.
WINDOW_TOKENS = WINDOW_CELLS


def _block(config: ModelConfig, width: int, context_width: int | None = None) -> Block:
    return Block(width, config.heads, config.head_dim, config.mlp_ratio, config.lambda_init, context_width,
                 config.head_norm)


def _blocks(config: ModelConfig, width: int, layers: int) -> nn.ModuleList:
    return nn.ModuleList(_block(config, width) for _ in range(layers))


class ObservationEncoder(nn.Module):
    """256 tokens -> `latent_tokens` latents of width `latent_width`, per agent row."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        if config.num_tokens < WINDOW_TOKENS + SLOT_TOKENS * config.num_slots:
            raise ValueError(f"num_tokens {config.num_tokens} cannot hold the window and {config.num_slots} slots")
        self.pad_token = config.pad_token
        self.token_embedding = nn.Embedding(config.vocab_size, config.width)
        self.position_embedding = nn.Embedding(config.num_tokens, config.width)
        self.slot_embedding = nn.Embedding(config.num_slots, config.width)
        # Token p of the slot region belongs to agent slot (p - 121) // 10; the window and the
        # tail belong to none (index num_slots selects an all-zero row, see _position_code).
        slot_of_token = torch.full((config.num_tokens,), config.num_slots, dtype=torch.long)
        slot_region = torch.arange(WINDOW_TOKENS, WINDOW_TOKENS + SLOT_TOKENS * config.num_slots)
        slot_of_token[slot_region] = (slot_region - WINDOW_TOKENS) // SLOT_TOKENS
        self.register_buffer("slot_of_token", slot_of_token, persistent=False)
        self.blocks = _blocks(config, config.width, config.encoder_layers)
        self.latents = nn.Parameter(torch.zeros(config.latent_tokens, config.latent_width))
        self.latent_block = _block(config, config.latent_width, context_width=config.width)
        self.latent_norm = RMSNorm(config.latent_width)

    def _position_code(self) -> torch.Tensor:
        """[num_tokens, width]: position embedding plus, on slot tokens, the slot embedding."""
        slots_and_none = F.pad(self.slot_embedding.weight, (0, 0, 0, 1))
        return self.position_embedding.weight + slots_and_none[self.slot_of_token]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        key_mask = obs != self.pad_token  # '!' tokens are never attended to
        x = self.token_embedding(obs) + self._position_code()
        for block in self.blocks:
            x = block(x, key_mask)
        latents = self.latents.expand(obs.shape[0], -1, -1)
        return self.latent_norm(self.latent_block(latents, key_mask, context=x))


class MessageDecoder(nn.Module):
    """One round for every agent row: self-attention over [z_u ; heard messages], then a single
    learnable query reads the result out -> h_u."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        width = config.latent_width
        self.slot_embedding = nn.Embedding(config.num_slots, width)
        self.blocks = _blocks(config, width, config.decoder_layers)
        self.query = nn.Parameter(torch.zeros(1, 1, width))
        self.readout = _block(config, width, context_width=width)
        self.out_norm = RMSNorm(width)

    def forward(self, latents: torch.Tensor, heard: torch.Tensor, heard_mask: torch.Tensor) -> torch.Tensor:
        rows = latents.shape[0]
        x = torch.cat([latents, heard + self.slot_embedding.weight], dim=1)
        key_mask = torch.cat([heard_mask.new_ones(rows, latents.shape[1]), heard_mask], dim=1)
        for block in self.blocks:
            x = block(x, key_mask)
        h = self.readout(self.query.expand(rows, -1, -1), key_mask, context=x)
        return self.out_norm(h[:, 0])


class LCMAPF(nn.Module):
    """The LC-MAPF policy network (docs/design.md 8)."""

    def __init__(self, config: ModelConfig = ModelConfig()) -> None:
        super().__init__()
        self.config = config
        self.encoder = ObservationEncoder(config)
        self.initial_message = nn.Parameter(torch.zeros(config.latent_width))
        self.decoder = MessageDecoder(config)
        self.message_head = nn.Linear(config.latent_width, config.latent_width, bias=False)
        self.action_head = nn.Linear(config.latent_width, NUM_ACTIONS, bias=False)  # a_t: the one that acts
        # a_{t+1}, a_{t+2}, ...: trained only, never read at inference
        self.future_heads = nn.ModuleList(nn.Linear(config.latent_width, NUM_ACTIONS, bias=False)
                                          for _ in range(config.future_heads))
        if config.init == "gpt2":
            self._init_gpt2()
        else:
            self.apply(self._init_fan_in)
            for learned_input in (self.encoder.latents, self.initial_message, self.decoder.query):
                nn.init.normal_(learned_input)

    @staticmethod
    def _init_fan_in(module: nn.Module) -> None:
        # Unit scale everywhere: every branch ends in an RMSNorm, so its output has unit RMS
        # whatever the weights, and a layer initialised small (GPT's 0.02) only trains with a
        # needlessly large effective learning rate. Measured on a synthetic task (lr 1e-3, 90
        # steps): loss 0.02 with this init, 0.63 with std 0.02 everywhere.
        if isinstance(module, nn.Linear):
            nn.init.normal_(module.weight, std=module.in_features**-0.5)
        elif isinstance(module, nn.Embedding):
            nn.init.normal_(module.weight)

    def _init_gpt2(self) -> None:
        """The authors' init: GPT-2's N(0, 0.02) for every linear map, embedding and learned
        query inside the encoder and the decoder (the message head included), their residual
        output projections (attention out, SwiGLU down) at 0.02 / sqrt(2 L) with L the layers of
        their stack; the rest keeps PyTorch's defaults, as their top-level module does not
        re-initialise it: N(0, 1) for m^0 and the heard-message slot embeddings, the
        kaiming-uniform Linear default for the action heads."""
        for stack, layers in ((self.encoder, self.config.encoder_layers), (self.decoder, self.config.decoder_layers)):
            for module in stack.modules():
                if isinstance(module, (nn.Linear, nn.Embedding)):
                    nn.init.normal_(module.weight, std=0.02)
            for name, parameter in stack.named_parameters():
                if name.endswith(("attn.out.weight", "mlp.down.weight")):
                    nn.init.normal_(parameter, std=0.02 / math.sqrt(2 * layers))
        nn.init.normal_(self.encoder.latents, std=0.02)
        nn.init.normal_(self.decoder.query, std=0.02)
        nn.init.normal_(self.message_head.weight, std=0.02)
        nn.init.normal_(self.initial_message)
        nn.init.normal_(self.decoder.slot_embedding.weight)
        for head in (self.action_head, *self.future_heads):
            head.reset_parameters()

    def compile(self, *args: Any, **kwargs: Any) -> None:
        """`torch.compile` the encoder and the decoder (one round, whatever the rounds) apart: the
        decoder's rounds share one graph, a fraction of the whole network as one graph to compile.
        Parameter names stay those of the plain model."""
        self.encoder.compile(*args, **kwargs)
        self.decoder.compile(*args, **kwargs)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def flops_per_row(self) -> int:
        """Matmul FLOPs of one agent row in a training step with the config's rounds: the forward's
        projections, MLPs, attention scores and value products (each map its own) and heads, times
        3 (the backward does two matmuls per forward one: every input here needs its gradient).
        Element-wise work (norms, softmax) is left out, as usual for model FLOPs utilisation."""
        c = self.config
        inner = c.heads * c.head_dim

        def block(tokens: int, width: int, keys: int, context_width: int | None = None) -> int:  # multiply-adds
            projections = (tokens * width * 5 * inner if context_width is None
                           else tokens * width * 2 * inner + keys * context_width * 3 * inner)
            attention = 2 * 2 * tokens * keys * inner  # two maps: scores and value products
            return projections + attention + tokens * inner * width + 3 * c.mlp_ratio * tokens * width**2

        encoder = (c.encoder_layers * block(c.num_tokens, c.width, c.num_tokens)
                   + block(c.latent_tokens, c.latent_width, c.num_tokens, c.width))
        stream = c.latent_tokens + c.num_slots
        decoder = (c.decoder_layers * block(stream, c.latent_width, stream)
                   + block(1, c.latent_width, stream, c.latent_width) + c.latent_width * NUM_ACTIONS)
        messages = (c.rounds - 1) * c.latent_width**2
        future = c.future_heads * c.latent_width * NUM_ACTIONS
        return 3 * 2 * (encoder + c.rounds * decoder + messages + future)

    def forward(self, obs: torch.Tensor, adj: torch.Tensor, rounds: int | None = None,
                message_failure: float = 0.0, neighbor_limit: int | None = None,
                generator: torch.Generator | None = None) -> torch.Tensor:
        """Action logits `[R, 5]` after the last round. See `round_logits` for the options."""
        return self.round_logits(obs, adj, rounds, message_failure, neighbor_limit, generator)[-1]

    def round_logits(self, obs: torch.Tensor, adj: torch.Tensor, rounds: int | None = None,
                     message_failure: float = 0.0, neighbor_limit: int | None = None,
                     generator: torch.Generator | None = None) -> torch.Tensor:
        """Action logits after round 1, 2, ..., rounds: `[rounds, R, 5]`.

        rounds: decoder passes, the paper's R (default: the config's); 1 = every agent on its own.
        message_failure: probability that a message from a neighbour (slots 1..12) arrives as
            N(0, 1) noise instead, drawn independently per agent, slot and round.
        neighbor_limit: hear only the first k slots of the adjacency (self included).
        adj must hold -1 or row indices of this batch (storage.collate guarantees it).
        """
        return self.communicate(self.encoder(obs.long()), adj, rounds, message_failure, neighbor_limit, generator)[0]

    def communicate(self, latents: torch.Tensor, adj: torch.Tensor, rounds: int | None = None,
                    message_failure: float = 0.0, neighbor_limit: int | None = None,
                    generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """From the encoder's latents (computed once per agent and step): `round_logits`, and the
        last round's features h_u `[R, latent_width]` that `future_logits` reads."""
        rounds = self.config.rounds if rounds is None else rounds
        if rounds < 1:
            raise ValueError(f"rounds must be >= 1 (decoder passes, the paper's R), got {rounds}")
        if not 0.0 <= message_failure <= 1.0:
            raise ValueError(f"message_failure must be in [0, 1], got {message_failure}")
        adj = adj.long()
        if neighbor_limit is not None:
            if neighbor_limit < 1:
                raise ValueError(f"neighbor_limit must be >= 1 (the agent itself), got {neighbor_limit}")
            adj = adj.masked_fill(torch.arange(adj.shape[1], device=adj.device) >= neighbor_limit, -1)
        heard_mask = adj >= 0
        rows = latents.shape[0]
        # What index -1 selects, past the last row: an empty slot carries zeros (hidden by the key
        # mask, as the paper's text has it) or m^0 (the authors' code: it shows through a
        # sequence-wide head norm).
        empty = (self.initial_message[None] if self.config.empty_slot == "learned"
                 else self.initial_message.new_zeros(1, self.initial_message.shape[0]))

        heard = self.initial_message.expand(rows, adj.shape[1], -1)
        logits = []
        for round_index in range(rounds):
            h = self.decoder(latents, heard, heard_mask)
            logits.append(self.action_head(h))
            if round_index == rounds - 1:
                break
            messages = self.message_head(h)
            heard = torch.cat([messages, empty.to(messages.dtype)])[adj]
            if message_failure > 0.0:
                heard = self._lose_messages(heard, heard_mask, message_failure, generator)
        return torch.stack(logits), h

    def future_logits(self, features: torch.Tensor) -> list[torch.Tensor]:
        """Logits `[R, 5]` of a_{t+1}, a_{t+2}, ... from the last round's features (training only)."""
        return [head(features) for head in self.future_heads]

    @staticmethod
    def _lose_messages(heard: torch.Tensor, heard_mask: torch.Tensor, probability: float,
                       generator: torch.Generator | None) -> torch.Tensor:
        draw = torch.rand(heard_mask.shape, device=heard.device, generator=generator)
        lost = (draw < probability) & heard_mask
        lost[:, 0] = False  # an agent always knows its own message
        noise = torch.randn(heard.shape, device=heard.device, generator=generator, dtype=heard.dtype)
        return torch.where(lost[..., None], noise, heard)
