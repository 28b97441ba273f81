"""Jacobian blocks from per-device entries, for the machine and control models, and the shared
evaluation of models whose equations are compiled kernels (:class:`KernelEvaluation`).

A model lists its entries as ``(rows (n,), cols (n,), values (b, n) or scalar)``, one position
per device each, in a fixed order. :class:`BlockBuilder` concatenates them and, once, splits the
positions into groups in which no position repeats (two devices on one bus share the bus-by-bus
positions; a :class:`~simcore.dae.Block` must not repeat one).
"""

from __future__ import annotations

import numpy as np

from simcore.dae import Block, EvalContext

Entry = tuple[np.ndarray, np.ndarray, "np.ndarray | float"]


class BlockBuilder:
    """Turns a model's entry list into blocks over a pattern fixed at the first call."""

    def __init__(self, layout):
        self.layout = layout  # its size is read at the first call, once every model is laid out
        self._groups: list[tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]] | None
        self._groups = None

    def blocks(self, entries: list[Entry], b: int) -> list[Block]:
        vals = np.concatenate(
            [np.broadcast_to(np.asarray(v, dtype=float), (b, np.size(r))) for r, _, v in entries],
            axis=1,
        )
        if self._groups is None:
            rows = np.concatenate([np.asarray(r, dtype=int) for r, _, _ in entries])
            cols = np.concatenate([np.asarray(c, dtype=int) for _, c, _ in entries])
            self._groups = _split(rows, cols, self.layout.n)
        return self.blocks_of(vals)

    def positioned(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> list[Block]:
        """Blocks of the values ``vals (b, k)`` a compiled kernel wrote at ``rows, cols (k,)``
        (the same positions at every call)."""
        if self._groups is None:
            self._groups = _split(np.asarray(rows, dtype=int), np.asarray(cols, dtype=int),
                                  self.layout.n)
        return self.blocks_of(vals)

    def blocks_of(self, vals: np.ndarray) -> list[Block]:
        out = []
        for idx, rows, cols, flat in self._groups:
            out.append(Block(rows, cols, vals if idx is None else vals[:, idx], flat))
        return out


def _split(rows: np.ndarray, cols: np.ndarray, n_all: int):
    flat = rows * n_all + cols
    if np.unique(flat).size == flat.size:
        return [(None, rows, cols, flat)]
    groups: list[list[int]] = []
    seen: list[set[int]] = []
    for k, pos in enumerate(flat.tolist()):
        for grp, s in zip(groups, seen, strict=True):
            if pos not in s:
                grp.append(k)
                s.add(pos)
                break
        else:
            groups.append([k])
            seen.append({pos})
    return [(np.array(g), rows[g], cols[g], flat[g]) for g in groups]


def kernel_rows(sel: np.ndarray) -> np.ndarray:
    """The batch rows ``sel`` as the compiled kernels take them (int64)."""
    return sel if sel.dtype == np.int64 else sel.astype(np.int64)


class KernelEvaluation:
    """``residual`` and ``jacobian`` of a model whose equations are compiled kernels.

    The model sets ``KERNELS = (residual, jacobian, residual_batch, jacobian_batch)`` (one
    realisation, then the loop over the batch rows), ``kernel_params()`` (the arguments after
    ``x, y``), ``jacobian_positions()`` (the rows and columns the Jacobian kernel writes) and
    ``_builder`` (a :class:`BlockBuilder`)."""

    KERNELS: tuple
    _builder: BlockBuilder

    def kernel_params(self) -> tuple:
        raise NotImplementedError

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def residual(self, ctx: EvalContext) -> None:
        self.KERNELS[2](kernel_rows(ctx.sel), ctx.x, ctx.y, *self.kernel_params(), ctx.f, ctx.g)

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        rows, cols = self.jacobian_positions()
        vals = np.empty((ctx.x.shape[0], rows.size))
        self.KERNELS[3](kernel_rows(ctx.sel), ctx.x, ctx.y, *self.kernel_params(), vals)
        return self._builder.positioned(rows, cols, vals)
