"""The 67-token vocabulary and the 256-token layout of one observation (docs/design.md 5).

Token-for-token MAPF-GPT's training observation; `tokenizer/csrc/vocab.hpp` is the C++ side of
the same table. `decode(tokens)` turns one row into text a person can read.
"""

from __future__ import annotations

import numpy as np

TOKENIZER_VERSION = 1  # recorded by shards and checkpoints; bump with any change to the format

# Who fills the 13 agent slots (docs/design.md 5), recorded beside TOKENIZER_VERSION by datasets,
# checkpoints and policies (absent: "path", the only rule before the option existed).
# "path": nearest by shortest path, reachable agents only (MAPF-GPT's training generator);
# "manhattan": nearest by |drow| + |dcol|, reachable or not (the LC-MAPF authors' generator).
NEIGHBOUR_RULES = ("path", "manhattan")
DEFAULT_NEIGHBOURS = "path"

VALUE_LIMIT = 20
VALUE_ZERO = 20  # id of the integer v in -20..+20 is VALUE_ZERO + v
BLOCKED = 41  # -80: obstacle, off-grid or unreachable
FAR_BELOW = 42  # -40: a cost difference below -20
FAR_ABOVE = 43  # +40: a cost difference above +20
NO_MOVE = 44  # history `n`; action a (0..4) has id NO_MOVE + 1 + a
GREEDY_ZERO = 50  # greedy bits b (up 8, down 4, left 2, right 1) have id GREEDY_ZERO + b
PAD = 66  # `!`
VOCAB_SIZE = 67

WINDOW_RADIUS = 5
WINDOW_SIDE = 2 * WINDOW_RADIUS + 1
WINDOW_CELLS = WINDOW_SIDE * WINDOW_SIDE  # tokens 0..120
NUM_SLOTS = 13
SLOT_TOKENS = 10  # drow, dcol, goal drow, goal dcol, h1..h5 (oldest first), greedy
SLOTS_BEGIN = WINDOW_CELLS  # tokens 121..250
HISTORY_LENGTH = 5
NUM_TOKENS = 256  # tokens 251..255 are padding

ACTION_LETTERS = "wudlr"  # action ids 0..4: wait, up, down, left, right

TOKEN_NAMES: tuple[str, ...] = (
    tuple(f"{v:+d}" if v else "0" for v in range(-VALUE_LIMIT, VALUE_LIMIT + 1))
    + ("-80", "-40", "+40")
    + ("n",) + tuple(ACTION_LETTERS)
    + tuple(format(bits, "04b") for bits in range(16))
    + ("!",)
)
assert len(TOKEN_NAMES) == VOCAB_SIZE


def token_name(token: int) -> str:
    """The vocabulary entry of one id ('-20'..'+20', '-80', 'n', 'u', '1010', '!', ...)."""
    return TOKEN_NAMES[token] if 0 <= token < VOCAB_SIZE else f"?{token}"


def _greedy_moves(token: int) -> str:
    """Greedy bits as the moves they allow: 1010 -> 'u.l.'."""
    bits = token - GREEDY_ZERO
    if not 0 <= bits < 16:
        return token_name(token)
    return "".join(letter if bits & (8 >> k) else "." for k, letter in enumerate("udlr"))


def _window_cell(token: int) -> str:
    return {BLOCKED: "##", FAR_BELOW: "<<", FAR_ABOVE: ">>"}.get(token, token_name(token))


def decode(tokens, neighbours=None) -> str:
    """A readable multi-line view of one observation row of 256 tokens.

    The 11x11 window is drawn as a grid of cost-to-go differences (`##` blocked, `<<` below
    -20, `>>` above +20, the centre in brackets), the 13 agent slots as a table. Pass the row's
    adjacency (`neighbours`, 13 agent indices) to show who fills each slot. Ids outside the
    vocabulary show as `?id` instead of failing, so a corrupt row can still be read.
    """
    row = np.asarray(tokens).reshape(-1)
    if row.shape != (NUM_TOKENS,):
        raise ValueError(f"decode expects {NUM_TOKENS} tokens, got {row.size}")
    row = row.astype(np.int64)
    agents = None if neighbours is None else np.asarray(neighbours).reshape(-1)
    if agents is not None and agents.shape != (NUM_SLOTS,):
        raise ValueError(f"decode expects {NUM_SLOTS} neighbour indices, got {agents.size}")

    lines = ["window: d(cell, goal) - d(position, goal)  (## blocked, << below -20, >> above +20)"]
    for r in range(WINDOW_SIDE):
        cells = []
        for c in range(WINDOW_SIDE):
            text = _window_cell(int(row[r * WINDOW_SIDE + c]))
            centre = r == c == WINDOW_RADIUS
            cells.append(f"[{text:>3}]" if centre else f" {text:>3} ")
        lines.append("".join(cells).rstrip())

    lines.append("slot agent  drow dcol  goal_drow goal_dcol  history  greedy")
    for j in range(NUM_SLOTS):
        slot = row[SLOTS_BEGIN + j * SLOT_TOKENS : SLOTS_BEGIN + (j + 1) * SLOT_TOKENS]
        who = "" if agents is None or agents[j] < 0 else str(int(agents[j]))
        if np.all(slot == PAD):
            lines.append(f"{j:>4} {who:>5}  (empty)")
            continue
        drow, dcol, goal_drow, goal_dcol = (token_name(int(t)) for t in slot[:4])
        history = "".join(token_name(int(t)) for t in slot[4 : 4 + HISTORY_LENGTH])
        lines.append(
            f"{j:>4} {who:>5}  {drow:>4} {dcol:>4}  {goal_drow:>9} {goal_dcol:>9}  "
            f"{history:<7}  {_greedy_moves(int(slot[-1]))}"
        )
    tail = row[SLOTS_BEGIN + NUM_SLOTS * SLOT_TOKENS :]
    lines.append("tail: " + " ".join(token_name(int(t)) for t in tail))
    return "\n".join(lines)
