"""Chunk planning: points grouped into chunks of about equal expected cost, determined by the
sweep file alone (never by the number of jobs), so results never depend on how they ran."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bifurcation import BifurcationSpec, point_cost
from .timing import TimingSpec

DEFAULT_CHUNKS = 64
DEFAULT_SEGMENTS = 8


@dataclass(frozen=True)
class Chunk:
    """One unit of scheduling: pieces of (point ids, chained?, chunk that hands on the start)."""

    id: int
    wave: int
    pieces: tuple        # ((ids tuple, chained bool, previous chunk id or -1), ...)
    cost: float

    @property
    def n_points(self) -> int:
        return sum(len(p[0]) for p in self.pieces)


def split_by_cost(costs: list[float], parts: int) -> list[tuple[int, int]]:
    """Cut a sequence into <= parts contiguous (start, stop) ranges of about equal total cost."""
    n = len(costs)
    parts = max(1, min(parts, n))
    cum = np.cumsum(costs)
    total = cum[-1]
    cuts = [0]
    for q in range(1, parts):
        c = int(np.searchsorted(cum, total * q / parts, side="left")) + 1
        c = min(max(c, cuts[-1] + 1), n - (parts - q))
        cuts.append(c)
    cuts.append(n)
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _independent(costs: list[float], parts: int) -> list[Chunk]:
    """Chunks of independent points 0..n-1, all in wave 0."""
    ranges = split_by_cost(costs, parts)
    return [Chunk(c, 0, ((tuple(range(a, b)), False, -1),), float(sum(costs[a:b])))
            for c, (a, b) in enumerate(ranges)]


def plan_timing(spec: TimingSpec) -> list[Chunk]:
    """(law, modes) points, cost ~ cases x (repeats + 1) x modes^2."""
    modes = spec.axes[2].values
    rungs = sum(spec.method_settings(m).rungs for m in spec.axes[1].values)
    costs = [rungs * (spec.repeats + 1) * modes[p % len(modes)] ** 2 for p in range(spec.n_points)]
    return _independent(costs, spec.chunks or spec.n_points)


def plan_bifurcation(spec: BifurcationSpec) -> list[Chunk]:
    """Independent points, or continuation chains cut into segments of equal expected cost:
    segment w of every chain runs in wave w, from the state the previous segment handed on."""
    nd, n1, n2 = spec.shape
    if spec.continuation == "none":
        costs = [point_cost(spec, p) for p in range(spec.n_points)]
        return _independent(costs, spec.chunks or DEFAULT_CHUNKS)
    axis = spec.axes[0]
    order = (sorted(range(n1), key=lambda i: axis.values[i]) if axis.numeric else list(range(n1)))
    chains = []
    for d, direction in enumerate(spec.directions):
        seq = order if direction == "up" else order[::-1]
        for j in range(n2):
            chains.append([(d * n2 + j) * n1 + i for i in seq])
    segments = spec.chunks or DEFAULT_SEGMENTS
    chunks = []
    per_chain = []
    for chain in chains:
        costs = [point_cost(spec, p) for p in chain]
        per_chain.append([(chain[a:b], float(sum(costs[a:b])))
                          for a, b in split_by_cost(costs, segments)])
    waves = max(len(s) for s in per_chain)
    previous = [-1] * len(chains)
    for w in range(waves):
        for c, segs in enumerate(per_chain):
            if w < len(segs):
                ids, cost = segs[w]
                chunk = Chunk(len(chunks), w, ((tuple(ids), True, previous[c]),), cost)
                previous[c] = chunk.id
                chunks.append(chunk)
    return chunks
