"""Observation tokens and communication adjacency for every agent (C++ core).

`tokenize(grid, positions, goals, history)` for one step, `Context(grid, goals)` to keep the
distance tables across steps (`.tokenize`, `.tokenize_trajectory`), `vocab` for the token table
and `decode`. The format is docs/design.md 5 (MAPF-GPT's training observation); `neighbours=`
picks the slot rule (NEIGHBOUR_RULES: "path", MAPF-GPT's, or "manhattan", the LC-MAPF authors').
"""

from tokenizer import vocab
from tokenizer.context import Context, tokenize, tokenize_samples
from tokenizer.vocab import (DEFAULT_NEIGHBOURS, NEIGHBOUR_RULES, NUM_SLOTS, NUM_TOKENS, PAD, TOKENIZER_VERSION,
                             VOCAB_SIZE, decode)

__all__ = [
    "Context",
    "DEFAULT_NEIGHBOURS",
    "NEIGHBOUR_RULES",
    "NUM_SLOTS",
    "NUM_TOKENS",
    "PAD",
    "TOKENIZER_VERSION",
    "VOCAB_SIZE",
    "decode",
    "tokenize",
    "tokenize_samples",
    "vocab",
]
