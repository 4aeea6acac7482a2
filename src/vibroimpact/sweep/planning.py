"""Chunk planning: points grouped into chunks of about equal expected cost, determined by the
sweep file alone (never by the number of jobs), so results never depend on how they ran."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bifurcation import BifurcationSpec, point_costs
from .timing import TimingSpec

CHUNKS_PER_WORKER = 8
MAX_CHUNK_POINTS = 4096
DEFAULT_SEGMENTS = 8


@dataclass(frozen=True)
class Chunk:
    """One unit of scheduling: pieces of (point ids, chained?, chunk that hands on the start)."""

    id: int
    wave: int
    pieces: tuple        # ((ids int64 array, chained bool, previous chunk id or -1), ...)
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


def _independent(ids: np.ndarray, costs: np.ndarray, parts: int) -> list[Chunk]:
    """Chunks of the independent points ``ids`` (in order), all in wave 0."""
    ranges = split_by_cost(costs, parts)
    return [Chunk(c, 0, ((ids[a:b], False, -1),), float(np.sum(costs[a:b])))
            for c, (a, b) in enumerate(ranges)]


def chunk_count(n_points: int, workers: int, given: int | None = None) -> int:
    """How many chunks ``n_points`` independent points make: ``sweep.chunks`` when given,
    else at least CHUNKS_PER_WORKER per worker (a slow chunk then holds up one worker for a
    small part of the run) and at most MAX_CHUNK_POINTS points per chunk (what the client
    holds per chunk stays bounded, whatever the sweep's size)."""
    if given is not None:
        return given
    return max(CHUNKS_PER_WORKER * workers, -(-n_points // MAX_CHUNK_POINTS))


def plan_timing(spec: TimingSpec, workers: int = 1, todo=None) -> list[Chunk]:
    """(law, modes) points, cost ~ cases x (repeats + 1) x modes^2."""
    modes = spec.axes[2].values
    rungs = sum(spec.method_settings(m).rungs for m in spec.axes[1].values)
    costs = np.array([rungs * (spec.repeats + 1) * modes[p % len(modes)] ** 2
                      for p in range(spec.n_points)], dtype=np.float64)
    return _independent(np.arange(spec.n_points), costs, spec.chunks or spec.n_points)


def plan_bifurcation(spec: BifurcationSpec, workers: int = 1, todo=None) -> list[Chunk]:
    """Independent points, or continuation chains cut into segments of equal expected cost:
    segment w of a chain runs after segment w - 1, from the state that one handed on.

    ``todo``: a boolean mask of the points still to compute (a resumed run; None: all).  A
    chain resumes at its first point not done: that segment's previous chunk is -1 and its
    start state is the one the chain's last finished point handed on (the caller has it)."""
    costs = point_costs(spec)
    if spec.continuation == "none":
        ids = np.arange(spec.n_points) if todo is None else np.flatnonzero(todo)
        if ids.size == 0:
            return []
        parts = chunk_count(ids.size, workers, spec.chunks)
        chunks = []
        for a, b in split_by_cost(costs[ids].tolist(), parts):
            for piece in np.array_split(np.arange(a, b), -(-(b - a) // MAX_CHUNK_POINTS)):
                chunks.append(Chunk(len(chunks), 0, ((ids[piece], False, -1),),
                                    float(np.sum(costs[ids[piece]]))))
        return chunks
    segments = spec.chunks or DEFAULT_SEGMENTS
    chunks = []
    for chain in chains(spec):
        if todo is not None:
            first = np.flatnonzero(todo[chain])
            chain = chain[first[0]:] if first.size else chain[:0]
        if chain.size == 0:
            continue
        previous = -1
        for w, (a, b) in enumerate(split_by_cost(costs[chain].tolist(), segments)):
            chunk = Chunk(len(chunks), w, ((chain[a:b], True, previous),),
                          float(np.sum(costs[chain[a:b]])))
            previous = chunk.id
            chunks.append(chunk)
    return chunks


def chains(spec: BifurcationSpec) -> list[np.ndarray]:
    """The continuation chains of a sweep: for each direction and grid value, the flat ids
    of its points in the order they are followed (by value, up or down)."""
    nd, n1, n2 = spec.shape
    axis = spec.axes[0]
    order = (np.array(sorted(range(n1), key=lambda i: axis.values[i])) if axis.numeric
             else np.arange(n1))
    out = []
    for d, direction in enumerate(spec.directions):
        seq = order if direction == "up" else order[::-1]
        for j in range(n2):
            out.append((d * n2 + j) * n1 + seq)
    return out
