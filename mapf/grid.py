"""The grid: obstacles indexed [row, col] (True = obstacle), plus optional start/goal labels.

Map text (docs/design.md 3.1): `.` free, `#` obstacle, `@` start-only, `$` goal-only, `!` free but
neither. Every public function of the package that takes a grid accepts a `Grid` or a bool
ndarray [H, W]; `as_grid` does the conversion.
"""

from __future__ import annotations

import hashlib
from typing import Union

import numpy as np

from mapf import _native

FREE, OBSTACLE, START_ONLY, GOAL_ONLY, NEITHER = ".", "#", "@", "$", "!"

# (may hold a start, may hold a goal) -> character, for free cells.
_LABEL_CHAR = {(True, True): FREE, (True, False): START_ONLY, (False, True): GOAL_ONLY, (False, False): NEITHER}
_CHAR_LABEL = {char: label for label, char in _LABEL_CHAR.items()}

# Moves of the five actions (docs/design.md 3.1): wait, up, down, left, right.
ACTION_DELTAS = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.int64)
ACTION_NAMES = ("wait", "up", "down", "left", "right")  # action ids 0..4, ACTION_DELTAS' rows
NUM_ACTIONS = len(ACTION_NAMES)


class Grid:
    """An immutable grid map.

    `obstacles` is bool [H, W]; `start_mask` / `goal_mask` say which free cells may hold a start
    or a goal (all free cells when not given). Arrays are stored read-only.
    """

    def __init__(self, obstacles: np.ndarray, start_mask: np.ndarray | None = None,
                 goal_mask: np.ndarray | None = None):
        obstacles = np.array(obstacles, dtype=bool)
        if obstacles.ndim != 2 or obstacles.shape[0] == 0 or obstacles.shape[1] == 0:
            raise ValueError(f"a grid must be a non-empty 2-D array, got shape {obstacles.shape}")
        self.has_labels = start_mask is not None or goal_mask is not None
        self.obstacles = _read_only(obstacles)
        self.start_mask = _read_only(self._mask(start_mask, "start_mask"))
        self.goal_mask = _read_only(self._mask(goal_mask, "goal_mask"))
        self._components: np.ndarray | None = None

    def _mask(self, mask: np.ndarray | None, what: str) -> np.ndarray:
        if mask is None:
            return ~self.obstacles
        mask = np.array(mask, dtype=bool)
        if mask.shape != self.obstacles.shape:
            raise ValueError(f"{what} has shape {mask.shape}, the grid {self.obstacles.shape}")
        bad = np.argwhere(mask & self.obstacles)
        if len(bad):
            raise ValueError(f"{what} marks obstacle cell {tuple(int(v) for v in bad[0])}")
        return mask

    # --- shape and cells -------------------------------------------------------------------
    @property
    def height(self) -> int:
        return self.obstacles.shape[0]

    @property
    def width(self) -> int:
        return self.obstacles.shape[1]

    @property
    def shape(self) -> tuple[int, int]:
        return self.obstacles.shape

    @property
    def free(self) -> np.ndarray:
        """bool [H, W], True where there is no obstacle."""
        return ~self.obstacles

    @property
    def num_free(self) -> int:
        return int(self.free.sum())

    def free_cells(self) -> np.ndarray:
        """All free cells as int64 [K, 2] (row, col), in row-major order."""
        return np.argwhere(self.free).astype(np.int64)

    def inside(self, row: int, col: int) -> bool:
        return 0 <= row < self.height and 0 <= col < self.width

    def is_free(self, row: int, col: int) -> bool:
        """False for obstacles and for cells off the grid."""
        return self.inside(row, col) and not self.obstacles[row, col]

    def neighbours(self, row: int, col: int) -> list[tuple[int, int]]:
        """Free 4-neighbours of (row, col) in action order: up, down, left, right."""
        return [(row + dr, col + dc) for dr, dc in ACTION_DELTAS[1:].tolist() if self.is_free(row + dr, col + dc)]

    # --- connectivity ----------------------------------------------------------------------
    def components(self) -> np.ndarray:
        """Component label per cell, int32 [H, W]: -1 for obstacles, 0..K-1 (row-major order)."""
        if self._components is None:
            self._components = _read_only(_native.connected_components(np.ascontiguousarray(self.obstacles)))
        return self._components

    @property
    def num_components(self) -> int:
        return int(self.components().max(initial=-1)) + 1

    def is_connected(self) -> bool:
        """True when all free cells form one region (and there is at least one)."""
        return self.num_components == 1

    def connected(self, a: tuple[int, int], b: tuple[int, int]) -> bool:
        """True when free cells a and b lie in the same component."""
        labels = self.components()
        return self.is_free(*a) and self.is_free(*b) and labels[a] == labels[b]

    # --- text ------------------------------------------------------------------------------
    @classmethod
    def from_text(cls, text: str, source: str = "map") -> Grid:
        """Parse map text; blank lines and surrounding whitespace are ignored.

        `source` names the text in errors (e.g. "maps.yaml: map 'x'"): rows are counted from 1.
        """
        rows = [line.strip() for line in text.splitlines() if line.strip()]
        if not rows:
            raise ValueError(f"{source}: empty map")
        width = len(rows[0])
        obstacles = np.zeros((len(rows), width), dtype=bool)
        start = np.zeros_like(obstacles)
        goal = np.zeros_like(obstacles)
        for r, line in enumerate(rows):
            if len(line) != width:
                raise ValueError(f"{source}: row {r + 1} has {len(line)} cells, row 1 has {width} (ragged map)")
            for c, char in enumerate(line):
                if char == OBSTACLE:
                    obstacles[r, c] = True
                elif char in _CHAR_LABEL:
                    start[r, c], goal[r, c] = _CHAR_LABEL[char]
                else:
                    raise ValueError(f"{source}: row {r + 1}, column {c + 1}: unknown map character {char!r}")
        labelled = any(char in line for line in rows for char in (START_ONLY, GOAL_ONLY, NEITHER))
        return cls(obstacles, start, goal) if labelled else cls(obstacles)

    def to_text(self) -> str:
        """Map text, one line per row, no trailing newline; labels written only if present."""
        lines = []
        for r in range(self.height):
            chars = [OBSTACLE if self.obstacles[r, c]
                     else _LABEL_CHAR[bool(self.start_mask[r, c]), bool(self.goal_mask[r, c])]
                     for c in range(self.width)]
            lines.append("".join(chars))
        return "\n".join(lines)

    # --- identity --------------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Grid):
            return NotImplemented
        return (self.shape == other.shape and np.array_equal(self.obstacles, other.obstacles)
                and np.array_equal(self.start_mask, other.start_mask)
                and np.array_equal(self.goal_mask, other.goal_mask))

    __hash__ = None  # grids compare by value; map_hash(grid) is the stable key for sets and dicts

    def __repr__(self) -> str:
        return f"Grid({self.height}x{self.width}, {self.num_free} free)"


GridLike = Union[Grid, np.ndarray]


def as_grid(grid: GridLike) -> Grid:
    """A `Grid` from a Grid or a bool ndarray [H, W] (True = obstacle)."""
    return grid if isinstance(grid, Grid) else Grid(np.asarray(grid))


def map_hash(grid: GridLike) -> str:
    """Identity of a map's obstacle layout: first 16 hex digits of SHA-256 over shape and cells.

    Labels do not count: two maps with the same obstacles are the same map for leakage checks.
    """
    obstacles = as_grid(grid).obstacles
    digest = hashlib.sha256(f"{obstacles.shape[0]}x{obstacles.shape[1]}:".encode())
    digest.update(np.packbits(obstacles).tobytes())
    return digest.hexdigest()[:16]


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array
