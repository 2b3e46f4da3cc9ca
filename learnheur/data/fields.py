"""Training data of map-shaped models, held compactly: inputs once per map, labels as positions.

A map-shaped model (:mod:`learnheur.models.field`) is fed one input image and one bound field per
problem (:meth:`~learnheur.domain.Domain.field_inputs`) and learns from the labelled states placed
in a field of shape ``(V, H, W)`` (:meth:`~learnheur.domain.Domain.field_index`). Held densely,
labels and masks cost ``5 V H W`` bytes a problem whether a state is labelled or not, and loading
every sample row first (:func:`~learnheur.data.load_dataset`) costs about 40 bytes a label more:
3,000 exhaustively labelled 64x64 DoubleIntegrator-v0 maps filled this machine's 24 GB.

Here the labels are read shard by shard (:func:`~learnheur.data.dataset.iter_shards`) and kept as
one position (int32) and one value (float32) each, problem after problem (:class:`FieldLabels`):
training reads a batch's predictions at those positions (:meth:`FieldLabels.gather`), and
evaluation makes a batch's dense target and mask (:meth:`FieldLabels.dense`). The inputs are computed
once per problem, in chunks, and stored as float16 when that is lossless for every value
(integer step counts up to 2048 and their power-of-two scalings are), float32 otherwise
(:class:`FieldInputs`). Nothing is approximated: a batch is the same with either storage.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
from collections.abc import Iterable, Mapping

import numpy as np

from learnheur.data.dataset import Dataset, concat_shards, iter_shards
from learnheur.domain import Domain

__all__ = ["FieldInputs", "FieldLabels", "load_field_data"]

#: Problems per call of ``Domain.field_inputs`` while the inputs are built.
CHUNK = 64


def _cat(parts: list[np.ndarray], dtype) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype)


def _labels_twice(flat: np.ndarray, count: np.ndarray, size: int) -> bool:
    """Whether some problem labels one position twice (``flat`` grouped by problem, ``count[p]``
    labels each, positions below ``size``). One count over the positions a problem (linear, where
    sorting all the keys cost about a second a shard of 9 million labels); an explorer closes each
    state once, so the answer is almost always no."""
    lo = 0
    for n in count.tolist():
        mine = flat[lo : lo + n]
        lo += n
        if n < 2:
            continue
        if 16 * n < size:  # few labels on a large field: sorting them is cheaper than a count
            if len(np.unique(mine)) < n:
                return True
        elif np.bincount(mine).max() > 1:
            return True
    return False


def _lossless_f16(a: np.ndarray) -> bool:
    with np.errstate(over="ignore"):
        return bool(np.array_equal(a.astype(np.float16).astype(np.float32), a))


@dataclasses.dataclass
class FieldInputs:
    """``Domain.field_inputs`` of every problem: ``x`` ``(P, C, H, W)`` and ``base`` ``(P, V, H, W)``.

    Stored as float16 where that reproduces every value exactly, else float32; :meth:`batch`
    returns float32 either way."""

    x: np.ndarray
    base: np.ndarray

    @classmethod
    def compute(cls, domain: Domain, context: Mapping[str, np.ndarray], goal: np.ndarray) -> FieldInputs:
        n = len(goal)
        x = base = None
        for i in range(0, n, CHUNK):
            sl = slice(i, min(i + CHUNK, n))
            cx, cb = domain.field_inputs(
                {k: np.asarray(v[sl]) for k, v in context.items()}, np.asarray(goal[sl])
            )
            cx, cb = (np.asarray(v, dtype=np.float32) for v in (cx, cb))
            if x is None:
                x = np.empty((n,) + cx.shape[1:], np.float16 if _lossless_f16(cx) else np.float32)
                base = np.empty((n,) + cb.shape[1:], np.float16 if _lossless_f16(cb) else np.float32)
            if x.dtype == np.float16 and not _lossless_f16(cx):
                x = x.astype(np.float32)
            if base.dtype == np.float16 and not _lossless_f16(cb):
                base = base.astype(np.float32)
            x[sl], base[sl] = cx, cb
        if x is None:
            raise ValueError("no problems to compute field inputs for")
        return cls(x, base)

    def __len__(self) -> int:
        return len(self.x)

    @property
    def field_shape(self) -> tuple[int, int, int]:
        return tuple(int(v) for v in self.base.shape[1:])

    def batch(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The inputs and bounds of the given problems, float32."""
        return self.x[rows].astype(np.float32), self.base[rows].astype(np.float32)


@dataclasses.dataclass
class FieldLabels:
    """Every problem's labels as flat field positions and values, problem after problem.

    Problem ``p``'s labels are ``flat[offsets[p]:offsets[p + 1]]`` (``slot * H * W + row * W +
    col`` in a ``shape = (V, H, W)`` field) and the same slice of ``value``, each position once.
    States outside the field (``field_index`` slot ``-1``: an absorbing goal-region state) are not
    kept; where one problem labels a state twice the later label is kept, as it would be when
    written into a dense field.
    """

    shape: tuple[int, int, int]
    offsets: np.ndarray
    flat: np.ndarray
    value: np.ndarray

    @classmethod
    def from_parts(
        cls, domain: Domain, shape: tuple[int, int, int], parts: Iterable[Dataset], *, exact_only: bool
    ) -> FieldLabels:
        """From datasets whose problems follow one another (shards in order, or one whole dataset)."""
        v, h, w = shape
        if v * h * w >= 2**31:
            raise ValueError(f"a field of shape {shape} has too many positions for int32 indices")
        counts: list[np.ndarray] = []
        flats: list[np.ndarray] = []
        values: list[np.ndarray] = []
        for part in parts:
            rows = np.flatnonzero(part.exact) if exact_only else np.arange(len(part))
            slot, r, c = (np.asarray(a, dtype=np.int64) for a in domain.field_index(part.state[rows]))
            inside = slot >= 0
            p = np.asarray(part.sample_problem)[rows][inside]
            flat = ((slot[inside] * h + r[inside]) * w + c[inside]).astype(np.int32)
            value = np.asarray(part.cost_to_go)[rows][inside].astype(np.float32)
            if len(p) and np.any(np.diff(p) < 0):  # group by problem, keeping each problem's order
                order = np.argsort(p, kind="stable")
                p, flat, value = p[order], flat[order], value[order]
            count = np.bincount(p, minlength=part.num_problems)
            if _labels_twice(flat, count, v * h * w):  # the later label wins, as in a dense field
                key = p * (v * h * w) + flat
                _, last = np.unique(key[::-1], return_index=True)
                keep = np.sort(len(key) - 1 - last)
                p, flat, value = p[keep], flat[keep], value[keep]
                count = np.bincount(p, minlength=part.num_problems)
            counts.append(count)
            flats.append(flat)
            values.append(value)
        count = np.concatenate(counts) if counts else np.zeros(0, np.int64)
        offsets = np.zeros(len(count) + 1, np.int64)
        np.cumsum(count, out=offsets[1:])
        return cls(tuple(shape), offsets, _cat(flats, np.int32), _cat(values, np.float32))

    @property
    def num_problems(self) -> int:
        return len(self.offsets) - 1

    def __len__(self) -> int:
        return len(self.flat)

    def count(self, rows: np.ndarray) -> int:
        rows = np.asarray(rows, dtype=np.int64)
        return int((self.offsets[rows + 1] - self.offsets[rows]).sum())

    def values(self, rows: np.ndarray) -> np.ndarray:
        """Every label of the given problems, one array: their slices of ``value`` joined (not through
        :meth:`gather`, whose index arrays take four times the labels' own memory)."""
        rows = np.asarray(rows, dtype=np.int64)
        if len(rows) == 0:
            return np.zeros(0, np.float32)
        lo, hi = self.offsets[rows], self.offsets[rows + 1]
        return np.concatenate([self.value[a:b] for a, b in zip(lo.tolist(), hi.tolist())])

    def gather(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The labels of the given problems as ``(batch row, flat position, value)`` arrays: a
        batch of fields ``(B, V, H, W)`` flattened to ``(B, V H W)`` holds label ``i`` at
        ``[row[i], position[i]]``."""
        rows = np.asarray(rows, dtype=np.int64)
        lo, hi = self.offsets[rows], self.offsets[rows + 1]
        n = hi - lo
        which = np.repeat(np.arange(len(rows)), n)
        take = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n) + np.repeat(lo, n)
        return which, self.flat[take], self.value[take]

    def dense(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The target ``(B, V, H, W)`` float32 (0 where unlabelled) and the mask of labelled positions."""
        size = int(np.prod(self.shape))
        target = np.zeros((len(rows), size), np.float32)
        mask = np.zeros((len(rows), size), bool)
        which, pos, value = self.gather(rows)
        target[which, pos] = value
        mask[which, pos] = True
        return target.reshape((len(rows),) + self.shape), mask.reshape((len(rows),) + self.shape)


def load_field_data(
    path: str | os.PathLike, domain: Domain, *, exact_only: bool, verify: bool = True
) -> tuple[Dataset, FieldInputs, FieldLabels]:
    """A dataset folder for a map-shaped model: its problems (no sample arrays), their inputs, and
    their labels, in one pass over the shards, so that memory holds the compact form only."""
    shards = iter_shards(path, verify=verify)
    first = next(shards)[1]
    shape = domain.field_inputs(
        {k: v[:1] for k, v in first.context.items()}, first.goal[:1]
    )[1].shape[1:]
    problems: list[Dataset] = []

    def each():  # every shard, kept without its samples once its labels are taken
        for shard in itertools.chain([first], (s for _, s in shards)):
            yield shard
            problems.append(shard.without_samples())

    labels = FieldLabels.from_parts(domain, tuple(int(v) for v in shape), each(), exact_only=exact_only)
    whole = concat_shards(problems)
    return whole, FieldInputs.compute(domain, whole.context, whole.goal), labels
