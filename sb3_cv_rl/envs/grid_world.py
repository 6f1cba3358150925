"""The book's grid value world, generalised to any layout of characters."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_cv_rl.keys import reject_unknown_keys

# FrozenLake's action order and the (row, column) step of each action.
LEFT, DOWN, RIGHT, UP = 0, 1, 2, 3
ACTION_NAMES = ("left", "down", "right", "up")
MOVES = ((0, -1), (1, 0), (0, 1), (-1, 0))

BOOK_LAYOUT = ("SFF", "FFG")
CELL_KINDS = "SFGH#"

_CELL_PIXELS = 64
_COLOURS = {  # RGB
    b"S": (200, 220, 255),
    b"F": (235, 235, 235),
    b"G": (120, 200, 120),
    b"H": (40, 60, 120),
    b"#": (90, 90, 90),
}


@dataclass
class GridWorldConfig:
    """Settings of :class:`GridWorldEnv`.

    :param layout: rows of the map, one character per cell: ``S`` start, ``F`` free,
        ``G`` goal (terminal), ``H`` hole (terminal), ``#`` wall (cannot be entered).
    :param slip_probability: chance [0, 1] that a move goes to one of the two perpendicular
        directions instead (half each), as on slippery FrozenLake.
    :param step_reward: reward for a move that does not end in a goal or a hole.
    :param goal_reward: reward for entering a goal cell.
    :param hole_reward: reward for entering a hole cell.
    """

    layout: tuple[str, ...] = BOOK_LAYOUT
    slip_probability: float = 0.0
    step_reward: float = 0.0
    goal_reward: float = 1.0
    hole_reward: float = 0.0

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> GridWorldConfig:
        """Build a config, rejecting unknown keys with a message that lists the valid ones."""
        reject_unknown_keys(kwargs, [f.name for f in fields(cls)], "GridWorld setting")
        config = cls(**kwargs)
        config.validate()
        return config

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad value."""
        if isinstance(self.layout, str):
            raise ValueError("layout must be a list of row strings, e.g. ['SFF', 'FFG']")
        rows = [str(row) for row in self.layout]
        if not rows or any(len(row) != len(rows[0]) for row in rows) or not rows[0]:
            raise ValueError("layout must be a non-empty list of rows of equal length")
        bad = sorted({c for row in rows for c in row} - set(CELL_KINDS))
        if bad:
            raise ValueError(f"layout has unknown cell(s) {bad}; valid cells: S F G H #")
        if sum(row.count("S") for row in rows) != 1:
            raise ValueError("layout must have exactly one start cell 'S'")
        if not any("G" in row for row in rows):
            raise ValueError("layout must have at least one goal cell 'G'")
        if not _finite_number(self.slip_probability) or not 0.0 <= self.slip_probability <= 1.0:
            raise ValueError(f"slip_probability must be a number in [0, 1], got {self.slip_probability!r}")
        for name in ("step_reward", "goal_reward", "hole_reward"):
            if not _finite_number(getattr(self, name)):
                raise ValueError(f"{name} must be a finite number, got {getattr(self, name)!r}")
        self.layout = tuple(rows)


def _finite_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


class GridWorldEnv(gym.Env):
    """
    ## Description
    The grid value world of the classic value-iteration example: the agent walks on a grid
    from the start cell to the goal. The default map is the book's 2 rows x 3 columns, start
    top-left, goal bottom-right::

        S F F
        F F G

    Any layout of ``S`` (start), ``F`` (free), ``G`` (goal), ``H`` (hole) and ``#`` (wall)
    works, with optional slippery moves and a reward per step. The full transition model is
    ``env.unwrapped.P`` in Gymnasium's toy_text format
    (``P[state][action] = [(probability, next_state, reward, terminated), ...]``), so
    :func:`sb3_cv_rl.tabular.value_iteration` plans on it exactly as on FrozenLake.

    ## Action Space
    ``Discrete(4)``, FrozenLake's order: 0 left, 1 down, 2 right, 3 up. A move off the grid or
    into a wall leaves the agent where it is.

    ## Observation Space
    ``Discrete(rows * cols)``: the agent's cell, ``row * cols + col``.

    ## Starting State
    The ``S`` cell.

    ## Rewards
    ``goal_reward`` (default +1) for entering a goal, ``hole_reward`` (default 0) for entering
    a hole, ``step_reward`` (default 0) for any other move.

    ## Episode End
    Terminated when the agent enters a goal or a hole. Truncated by the time limit
    (``max_episode_steps=100`` for ``sb3_cv_rl/GridWorld-v0``).

    ## Information
    ``step`` and ``reset`` return ``info`` with:

    - ``prob``: probability of the transition that happened (1.0 at reset),
    - ``action_mask``: ``int8`` array of shape (4,), 1 where the move changes the cell
      (the moves the book marks X are 0),
    - ``is_success``: whether the agent is on a goal cell.

    ## Arguments
    ``gym.make("sb3_cv_rl/GridWorld-v0", layout=["SFFF", "F#FH", "FFFG"], slip_probability=0.2,
    step_reward=-0.01, render_mode="rgb_array")``. ``render_mode`` is ``"ansi"`` or
    ``"rgb_array"``.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        """
        :param render_mode: ``None``, ``"ansi"`` or ``"rgb_array"``.
        :param config: any field of :class:`GridWorldConfig`.
        """
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported; use one of {self.metadata['render_modes']}"
            )
        self.config = GridWorldConfig.from_kwargs(**config)
        self.render_mode = render_mode
        # The map as FrozenLake stores it, so tools that draw toy_text maps work on both.
        self.desc = np.asarray([list(row) for row in self.config.layout], dtype="S1")
        self.nrow, self.ncol = self.desc.shape
        n_states = self.nrow * self.ncol
        self.observation_space = spaces.Discrete(n_states)
        self.action_space = spaces.Discrete(len(MOVES))
        self.initial_state = int(np.flatnonzero(self.desc.ravel() == b"S")[0])
        self.action_masks = np.array(
            [[self._moved(s, a) != s for a in range(4)] for s in range(n_states)], dtype=np.int8
        )
        self.P = self._transition_model()
        self.s = self.initial_state
        self.lastaction: int | None = None

    # -- model -------------------------------------------------------------------------
    def _moved(self, state: int, action: int) -> int:
        """Cell reached by moving ``action`` from ``state`` (walls and edges block)."""
        row, col = divmod(state, self.ncol)
        d_row, d_col = MOVES[action]
        new_row, new_col = row + d_row, col + d_col
        if not (0 <= new_row < self.nrow and 0 <= new_col < self.ncol):
            return state
        if self.desc[new_row, new_col] == b"#":
            return state
        return new_row * self.ncol + new_col

    def _transition_model(self) -> dict[int, dict[int, list[tuple[float, int, float, bool]]]]:
        slip = float(self.config.slip_probability)
        model: dict[int, dict[int, list[tuple[float, int, float, bool]]]] = {}
        for state in range(self.nrow * self.ncol):
            model[state] = {}
            cell = self.desc.ravel()[state]
            for action in range(4):
                if cell in (b"G", b"H", b"#"):
                    # Absorbing: the episode is over (or the cell cannot be occupied).
                    model[state][action] = [(1.0, state, 0.0, True)]
                    continue
                outcomes: dict[int, float] = {}
                branches = [(action, 1.0 - slip), ((action - 1) % 4, slip / 2), ((action + 1) % 4, slip / 2)]
                for actual, probability in branches:
                    if probability > 0:
                        nxt = self._moved(state, actual)
                        outcomes[nxt] = outcomes.get(nxt, 0.0) + probability
                model[state][action] = [
                    (probability, nxt, *self._reward_and_end(nxt)) for nxt, probability in outcomes.items()
                ]
        return model

    def _reward_and_end(self, state: int) -> tuple[float, bool]:
        cell = self.desc.ravel()[state]
        if cell == b"G":
            return float(self.config.goal_reward), True
        if cell == b"H":
            return float(self.config.hole_reward), True
        return float(self.config.step_reward), False

    def _info(self, probability: float) -> dict[str, Any]:
        return {
            "prob": float(probability),
            "action_mask": self.action_masks[self.s].copy(),
            "is_success": bool(self.desc.ravel()[self.s] == b"G"),
        }

    # -- Gymnasium API -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.s = self.initial_state
        self.lastaction = None
        return int(self.s), self._info(1.0)

    def step(self, action: int):
        transitions = self.P[self.s][int(action)]
        if len(transitions) == 1:
            index = 0
        else:
            probabilities = np.array([t[0] for t in transitions])
            index = int(self.np_random.choice(len(transitions), p=probabilities / probabilities.sum()))
        probability, next_state, reward, terminated = transitions[index]
        self.s = next_state
        self.lastaction = int(action)
        return int(next_state), reward, terminated, False, self._info(probability)

    def render(self) -> str | np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='ansi' or 'rgb_array'")
            return None
        if self.render_mode == "ansi":
            return self._render_text()
        return self._render_rgb()

    def _render_text(self) -> str:
        rows = [[c.decode() for c in row] for row in self.desc]
        row, col = divmod(self.s, self.ncol)
        rows[row][col] = "A"
        header = f"  ({ACTION_NAMES[self.lastaction]})\n" if self.lastaction is not None else ""
        return header + "\n".join(" ".join(r) for r in rows) + "\n"

    def _render_rgb(self) -> np.ndarray:
        import cv2

        size = _CELL_PIXELS
        image = np.zeros((self.nrow * size, self.ncol * size, 3), dtype=np.uint8)
        for (row, col), cell in np.ndenumerate(self.desc):
            top, left = row * size, col * size
            image[top : top + size, left : left + size] = _COLOURS[cell]
            cv2.rectangle(image, (left, top), (left + size - 1, top + size - 1), (60, 60, 60), 1)
            if cell in (b"S", b"G", b"H"):
                cv2.putText(image, cell.decode(), (left + 4, top + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        row, col = divmod(self.s, self.ncol)
        centre = (col * size + size // 2, row * size + size // 2)
        cv2.circle(image, centre, size // 4, (220, 60, 40), -1, lineType=cv2.LINE_AA)
        return image
