"""Training/validation splits of a task for the predictive objective (paper Eq. 3).

Splits keep temporal blocks: the samples (in time order) are cut into contiguous
blocks and alternate blocks go to training and validation, so both halves span
the whole run and each holds a set-point change when the run has one. A
user-given `TaskData.train_mask` replaces the block split.

By default a task has one split (Eq. 3 as published: its training half gives the
posterior, its validation half is scored). Few-shot splits (a handful of training
points, as in ALPaCA) are an extension, on with few_shot_weight > 0: with only
large training splits the prior variances lambda are weakly identified (the
posterior forgets the prior), while the few-shot splits make the objective depend
on how well the prior alone predicts, which is what online adaptation starts from
(docs/platform-notes.md, "Learning").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from robot_stack.learning.task_data import TaskData


@dataclass(frozen=True)
class Split:
    """Indices of the training and validation samples of one split, and its weight in the objective."""

    train: np.ndarray
    val: np.ndarray
    weight: float


def block_split(task: TaskData, n_blocks: int) -> tuple[np.ndarray, np.ndarray]:
    """Training and validation indices: the user's mask, else alternating contiguous time blocks."""
    if task.train_mask is not None:
        return np.flatnonzero(task.train_mask), np.flatnonzero(~task.train_mask)
    n = task.n_samples
    if n < 2:
        raise ValueError(f"task {task.name!r} has {n} sample(s); a training/validation split needs at least 2")
    order = np.argsort(task.t, kind="stable")
    n_blocks = int(max(2, min(n_blocks, n)))
    blocks = np.array_split(order, n_blocks)
    train = np.sort(np.concatenate(blocks[0::2]))
    val = np.sort(np.concatenate(blocks[1::2]))
    return train, val


def task_splits(task: TaskData, n_blocks: int = 10, few_shot_sizes: Sequence[int] = (2, 5, 10),
                few_shot_weight: float = 0.0, rng: np.random.Generator | None = None,
                context_size: int | None = None) -> list[Split]:
    """The splits of one task; the weights add up to 1.

    Eq. 3's split: D_v the validation blocks, D_t the training blocks, or `context_size` samples
    drawn from them (None: all). With few_shot_weight = 0 that split alone, weight 1.
    Else the full block split gets weight 1 - few_shot_weight; each few-shot split (a
    random subset of `k` training samples, k in few_shot_sizes and smaller than
    the training split) shares few_shot_weight. Deterministic for a given rng.
    """
    if not 0.0 <= few_shot_weight < 1.0:
        raise ValueError(f"few_shot_weight must be in [0, 1), got {few_shot_weight}")
    rng = np.random.default_rng(0) if rng is None else rng
    train, val = block_split(task, n_blocks)
    context = train
    if context_size is not None:
        if isinstance(context_size, bool) or int(context_size) < 1:
            raise ValueError(f"context_size must be an integer >= 1 or None, got {context_size!r}")
        if int(context_size) < train.size:
            context = np.sort(rng.choice(train, size=int(context_size), replace=False))
    sizes = [int(k) for k in few_shot_sizes if 0 < int(k) < train.size]
    if not sizes or few_shot_weight == 0.0:
        return [Split(context, val, 1.0)]
    splits = [Split(context, val, 1.0 - few_shot_weight)]
    for k in sizes:
        sub = np.sort(rng.choice(train, size=k, replace=False))
        splits.append(Split(sub, val, few_shot_weight / len(sizes)))
    return splits
