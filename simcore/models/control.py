"""Shared plumbing of the control models (exciter, governor, PSS) of synchronous machines.

Each control device has its own states (contiguous, device-major), optionally its own
algebraic variables, and parameters ``(B, n)``. It reads its machine's variables and adds its
output to a row the machine (or another control) owns. Limits are re-evaluated at every
residual evaluation (so at every Newton iteration); ``limits_active = False`` linearises
without them (small-signal analysis at the operating point).
"""

from __future__ import annotations

from dataclasses import fields
from typing import ClassVar

import numpy as np

from simcore.dae import Block, EvalContext, Layout
from simcore.models.blocks import BlockBuilder, KernelEvaluation


class ControlModel(KernelEvaluation):
    name = "control"
    STATES: tuple[str, ...] = ()
    ALGEBS: tuple[str, ...] = ()
    MASS: ClassVar[dict[str, str]] = {}  # state -> parameter holding its time constant (mass entry)

    def __init__(self, layout: Layout, data: list, labels: list[str], B: int):
        self.layout = layout
        self.n = len(data)
        self.B = B
        self.labels = labels
        self.data = data
        names = [f.name for f in fields(data[0]) if f.name not in ("bus", "gen_index")]
        self.p = {k: np.broadcast_to(np.array([getattr(d, k) for d in data], dtype=float),
                                     (B, self.n)) for k in names}
        self.status = np.ones((B, self.n))
        ns = len(self.STATES)
        start = layout.add_states([f"{lab}.{s}" for lab in labels for s in self.STATES])
        self.x_idx = start + np.arange(ns * self.n).reshape(self.n, ns)
        na = len(self.ALGEBS)
        self.y_idx = np.zeros((self.n, 0), dtype=int)
        if na:
            ystart = layout.add_algebs([f"{lab}.{a}" for lab in labels for a in self.ALGEBS])
            self.y_idx = ystart + np.arange(na * self.n).reshape(self.n, na)
        self.limits_active = True
        self.setpoints: dict[str, np.ndarray] = {}
        self._builder = BlockBuilder(layout)

    # kernels of the subclass (its file): (residual, Jacobian, their batch loops); see
    # simcore.models.gsc for the convention. ``KERNEL_PARAMS``: the columns of ``prm (B, n, k)``.
    KERNELS: ClassVar[tuple] = ()
    KERNEL_PARAMS: ClassVar[tuple[str, ...]] = ()

    def packed_params(self) -> np.ndarray:
        """``(B, n, len(KERNEL_PARAMS))``, re-read from ``self.p`` when it changed."""
        key = tuple(id(self.p[k]) for k in self.KERNEL_PARAMS)
        if getattr(self, "_prm_key", None) != key:
            self._prm = np.ascontiguousarray(
                np.stack([self.p[k] for k in self.KERNEL_PARAMS], axis=-1), dtype=float)
            self._prm_key = key
        return self._prm

    def kernel_params(self) -> tuple:
        """The arguments of the subclass's kernels after ``b, x, y`` (subclasses)."""
        raise NotImplementedError

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of the values the Jacobian kernel writes (subclasses)."""
        raise NotImplementedError

    def _positions(self, entries) -> tuple[np.ndarray, np.ndarray]:
        """Entry-major ``(rows, cols)`` of ``[(rows (n,), cols (n,)), ...]`` (built once)."""
        if getattr(self, "_pos", None) is None:
            self._pos = (np.concatenate([r for r, _ in entries]).astype(np.int64),
                         np.concatenate([c for _, c in entries]).astype(np.int64))
        return self._pos

    def col(self, state: str) -> np.ndarray:
        return self.x_idx[:, self.STATES.index(state)]

    def algeb_col(self, name: str) -> np.ndarray:
        return self.layout.nx + self.y_pos(name)

    def y_pos(self, name: str) -> np.ndarray:
        """Positions in ``y`` of algebraic ``name`` of every device, ``(n,)``."""
        return self.y_idx[:, self.ALGEBS.index(name)]

    def _params(self, ctx: EvalContext) -> dict:
        return self.p if ctx.full else {k: v[ctx.sel] for k, v in self.p.items()}

    def _states(self, arr: np.ndarray) -> np.ndarray:
        s0, ns = self.x_idx[0, 0], len(self.STATES)
        return arr[:, s0 : s0 + ns * self.n].reshape(-1, self.n, ns)

    def blocks(self, entries, b: int) -> list[Block]:
        return self._builder.blocks(entries, b)

    def mass_blocks(self, B: int) -> list[Block]:
        out = []
        for state in self.STATES:
            key = self.MASS.get(state)
            vals = np.ones((B, self.n)) if key is None else np.array(self.p[key])
            out.append(Block(self.col(state), self.col(state), vals))
        return out

    def angle_stiff(self) -> np.ndarray:
        return np.zeros(self.B, dtype=bool)

    def active_limits(self, x: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
        """``{"<label>.<limit>": (B,) bool}``: limits binding at ``(x, y)`` (subclasses)."""
        return {}
