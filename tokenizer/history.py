"""The move history an observation is made from: every agent's last HISTORY_LENGTH moves
(action ids 0..4), oldest first, as the slot tokens h1..h5 hold them; NOT_YET before the
episode has had that many steps (written as the token `n`, vocab.NO_MOVE)."""

from __future__ import annotations

import numpy as np

from tokenizer.vocab import HISTORY_LENGTH

NOT_YET = -1  # a history entry older than the episode


def empty_history(num_agents: int) -> np.ndarray:
    """int8 [N, HISTORY_LENGTH], every entry NOT_YET: the history at an episode's first step."""
    return np.full((num_agents, HISTORY_LENGTH), NOT_YET, dtype=np.int8)


def push_history(history: np.ndarray, moves: np.ndarray) -> np.ndarray:
    """Drop each agent's oldest move and append the newest (oldest first, as the tokens are)."""
    return np.concatenate([history[:, 1:], moves[:, None].astype(np.int8)], axis=1)
