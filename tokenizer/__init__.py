"""Observation tokens and communication adjacency for every agent (C++ core).

`tokenize(grid, positions, goals, history)` for one step, `Context(grid, goals)` to keep the
distance tables across steps (`.tokenize`, `.tokenize_trajectory`), `vocab` for the token table
and `decode`, `history` for the move history the tokens read. Every other package takes the
format's constants (tokens, slots, history length, vocabulary) from here. The format is docs/design.md 5 (MAPF-GPT's training observation); `neighbours=`
picks the slot rule (NEIGHBOUR_RULES: "path", MAPF-GPT's, or "manhattan", the LC-MAPF authors').
"""

from tokenizer import vocab
from tokenizer.context import Context, tokenize, tokenize_samples
from tokenizer.history import NOT_YET, empty_history, push_history
from tokenizer.vocab import (DEFAULT_NEIGHBOURS, HISTORY_LENGTH, NEIGHBOUR_RULES, NUM_SLOTS, NUM_TOKENS, PAD,
                             SLOT_TOKENS, TOKENIZER_VERSION, VOCAB_SIZE, WINDOW_CELLS, decode)

__all__ = [
    "Context",
    "DEFAULT_NEIGHBOURS",
    "HISTORY_LENGTH",
    "NEIGHBOUR_RULES",
    "NOT_YET",
    "NUM_SLOTS",
    "NUM_TOKENS",
    "PAD",
    "SLOT_TOKENS",
    "TOKENIZER_VERSION",
    "VOCAB_SIZE",
    "WINDOW_CELLS",
    "decode",
    "empty_history",
    "push_history",
    "tokenize",
    "tokenize_samples",
    "vocab",
]
