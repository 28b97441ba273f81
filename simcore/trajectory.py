"""Recording chosen variables of every realisation at every accepted step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd


@dataclass(frozen=True)
class Trajectory:
    """``t (T,)`` and ``values (B, T, k)`` of the variables ``names``; angles unwrapped (rad).

    A failed realisation holds NaN after its failure. An event appears as two rows with the
    same time (before and after)."""

    t: np.ndarray
    values: np.ndarray
    names: list[str]

    def column(self, name: str) -> np.ndarray:
        """``(B, T)`` values of one variable."""
        return self.values[:, :, self.names.index(name)]

    def to_frame(self, b: int = 0) -> pd.DataFrame:
        return pd.DataFrame(self.values[b], columns=self.names).assign(t=self.t)


class TrajectoryRecorder:
    """Integrator observer storing ``z[:, cols]`` (angle columns unwrapped with the offset)."""

    def __init__(self, cols: np.ndarray, names: list[str], angle_mask: np.ndarray):
        self.cols = np.asarray(cols, dtype=int)
        self.names = names
        self.angle = np.asarray(angle_mask, dtype=float)[self.cols]  # 1 where a column is an angle
        self.t: list[float] = []
        self.rows: list[np.ndarray] = []

    def _take(self, z, offset, alive=None):
        row = z[:, self.cols] + offset[:, None] * self.angle[None, :]
        if alive is not None:
            row = np.where(alive[:, None], row, np.nan)
        return row

    def start(self, t, z, offset) -> None:
        self.t, self.rows = [t], [self._take(z, offset)]

    def step(self, t0, t1, z0, z1, offset, alive) -> None:
        self.t.append(t1)
        self.rows.append(self._take(z1, offset, alive))

    def result(self) -> Trajectory:
        return Trajectory(np.array(self.t), np.stack(self.rows, axis=1), list(self.names))
