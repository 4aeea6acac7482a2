"""Checkpoints: each finished chunk in ``<output>.parts/chunk-NNNNNN.npz`` (written atomically
by the parent process only), with the fingerprint that makes ``resume`` refuse to mix sweeps.

A chunk file carries its chunk id and the sweep's fingerprint.  On resume a chunk file is
used only if it loads and passes every check (its id, the fingerprint, the planned point ids,
array shapes and dtypes, the same variables as the other chunks); any other file is named in
one warning on the "vibroimpact" logger and its chunk is computed again, so nothing damaged
or foreign is ever merged.  A directory that cannot be used at all is refused up front.
"""

from __future__ import annotations

import collections
import hashlib
import json
import logging
import os
import re
import shlex

import numpy as np

from .._version import __version__
from ..io import atomic_write
from ..scene import scene_to_toml
from .planning import Chunk
from .spec import SweepSpec

log = logging.getLogger("vibroimpact")

CHUNK_ID = "_chunk_id"
FINGERPRINT = "_fingerprint"
_CHUNK_NAME = re.compile(r"chunk-(\d{6})\.npz")


def checkpoint_dir_for(output: str | os.PathLike[str]) -> str:
    """Where the chunks of a sweep writing ``output`` are checkpointed: ``<output>.parts``."""
    return os.fspath(output) + ".parts"


def sweep_fingerprint(spec: SweepSpec) -> str:
    """sha256 of the package version, the sweep file text and the resolved base scene."""
    h = hashlib.sha256()
    for part in (__version__, spec.kind, spec.text, scene_to_toml(spec.base)):
        h.update(part.encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()


class Checkpoints:
    """Finished chunks on disk next to the output (parent process only)."""

    FINGERPRINT = "fingerprint.json"

    def __init__(self, directory: str, spec: SweepSpec, chunks: list[Chunk]):
        self.dir = directory
        self.chunks = {c.id: c for c in chunks}
        self.meta = {"fingerprint": sweep_fingerprint(spec), "vibroimpact_version": __version__,
                     "sweep_file": spec.source, "chunks": len(chunks)}

    def _chunk_path(self, cid: int) -> str:
        return os.path.join(self.dir, f"chunk-{cid:06d}.npz")

    def _unusable(self, why: str) -> ValueError:
        return ValueError(f"{self.dir}: {why}; remove it (rm -r {shlex.quote(self.dir)}) "
                          "to start the sweep over")

    def check(self, resume: bool) -> None:
        """Refuse to mix: an existing directory needs ``resume``, a matching fingerprint, and
        must be a readable, writable directory."""
        if not os.path.isdir(self.dir):
            if os.path.lexists(self.dir):
                raise self._unusable("exists and is not a checkpoint directory")
            return
        try:
            names = os.listdir(self.dir)
        except OSError as err:
            raise self._unusable(f"cannot be read ({err.strerror})") from None
        if not os.access(self.dir, os.W_OK | os.X_OK):
            raise self._unusable("is not writable")
        meta_path = os.path.join(self.dir, self.FINGERPRINT)
        if not os.path.lexists(meta_path):
            if any(n.startswith("chunk-") for n in names):
                raise self._unusable(f"checkpoints without {self.FINGERPRINT}")
            return
        if not resume:
            raise ValueError(f"{self.dir}: checkpoints of an unfinished sweep exist; rerun with "
                             "--resume to continue it, or delete the directory to start over")
        old = _read_meta(meta_path)
        if old is None:
            raise self._unusable(f"{self.FINGERPRINT} is unreadable")
        if old.get("fingerprint") != self.meta["fingerprint"]:
            why = ("the vibroimpact version differs "
                   f"({old.get('vibroimpact_version')} != {__version__})"
                   if old.get("vibroimpact_version") != __version__
                   else "the sweep file or its base scene changed")
            raise ValueError(f"--resume: {self.dir} was made by a different sweep ({why}; "
                             f"fingerprint {str(old.get('fingerprint'))[:12]} != "
                             f"{self.meta['fingerprint'][:12]}); delete it to start over")
        if old.get("chunks") != self.meta["chunks"]:
            raise ValueError(f"--resume: {self.dir} has a different chunking; delete it to start over")

    def open(self) -> dict[int, dict]:
        """Create the directory (and fingerprint) if needed; return the usable finished chunks
        (each damaged or foreign file is named in a warning and left to be recomputed)."""
        os.makedirs(self.dir, exist_ok=True)
        meta_path = os.path.join(self.dir, self.FINGERPRINT)
        if not os.path.exists(meta_path):
            text = json.dumps(self.meta, indent=1).encode("utf-8")
            atomic_write(meta_path, lambda tmp: _write_bytes(tmp, text))
        done = {}
        for name in sorted(os.listdir(self.dir)):
            path = os.path.join(self.dir, name)
            match = _CHUNK_NAME.fullmatch(name)
            if name.startswith(".tmp-"):
                os.remove(path)           # a write that a kill interrupted
            elif name == self.FINGERPRINT:
                continue
            elif match is None or int(match[1]) not in self.chunks:
                log.warning("checkpoint directory: ignoring %s (not a chunk of this sweep)", path)
            else:
                cid = int(match[1])
                arrays, why = self._load(path, cid)
                if arrays is None:
                    log.warning("checkpoint %s is damaged (%s); recomputing chunk %d",
                                path, why, cid)
                else:
                    done[cid] = arrays
        return self._consistent(done)

    def _load(self, path: str, cid: int) -> tuple[dict | None, str]:
        """The data arrays of a chunk file, or None and why it cannot be used."""
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}     # reads every member, checking its CRC
        except Exception as err:  # noqa: BLE001 -- any damage a file can have means recompute
            return None, _one_line(f"{type(err).__name__}: {err}")
        stored_id = arrays.pop(CHUNK_ID, None)
        stored_fp = arrays.pop(FINGERPRINT, None)
        if stored_id is None or stored_id.shape != () or stored_id.dtype.kind not in "iu":
            return None, "no chunk id inside"
        if int(stored_id) != cid:
            return None, f"it holds chunk {int(stored_id)}"
        if stored_fp is None or stored_fp.shape != () or str(stored_fp) != self.meta["fingerprint"]:
            return None, "written by a different sweep"
        why = self._shape_problem(arrays, cid)
        return (None, why) if why else (arrays, "")

    def _shape_problem(self, arrays: dict, cid: int) -> str:
        """Why the arrays are not one row per planned point of chunk ``cid`` ('' if they are)."""
        planned = np.sort(np.concatenate([np.asarray(p[0], dtype=np.int64)
                                          for p in self.chunks[cid].pieces]))
        pid = arrays.get("pid")
        if pid is None or pid.ndim != 1 or pid.dtype.kind not in "iu":
            return "no point ids"
        if not np.array_equal(np.sort(pid), planned):
            return "its point ids are not those of the chunk"
        for key, values in arrays.items():
            if values.ndim == 0 or values.shape[0] != planned.size:
                return f"{key} has shape {values.shape}, not one row per point"
            if values.dtype.kind not in "biufU":
                return f"{key} has dtype {values.dtype}"
        return ""

    def _consistent(self, done: dict[int, dict]) -> dict[int, dict]:
        """Keep the chunks whose variables (names, dtype kinds, row shapes) are those of the
        largest group; when no group is the largest, recompute them all."""
        signatures = {cid: _signature(arrays) for cid, arrays in done.items()}
        counts = collections.Counter(signatures.values()).most_common()
        if len(counts) <= 1:
            return done
        keep = counts[0][0] if counts[0][1] > counts[1][1] else None
        for cid in sorted(done):
            if signatures[cid] != keep:
                log.warning("checkpoint %s is damaged (its variables differ from the other "
                            "chunks'); recomputing chunk %d", self._chunk_path(cid), cid)
                del done[cid]
        return done

    def save(self, cid: int, arrays: dict) -> None:
        """Write one finished chunk, with its id and the sweep's fingerprint inside."""
        tagged = dict(arrays)
        tagged[CHUNK_ID] = np.int64(cid)
        tagged[FINGERPRINT] = np.str_(self.meta["fingerprint"])
        atomic_write(self._chunk_path(cid), lambda tmp: np.savez(tmp, **tagged), suffix=".npz")


def _signature(arrays: dict) -> tuple:
    """What every chunk of one sweep shares: each variable's name, dtype kind and row shape
    (strings vary in length between chunks)."""
    return tuple(sorted((k, v.dtype.kind, 0 if v.dtype.kind == "U" else v.dtype.itemsize,
                         v.shape[1:]) for k, v in arrays.items()))


def _read_meta(path: str) -> dict | None:
    """The fingerprint file as a dict, or None if it cannot be read as one."""
    try:
        with open(path, encoding="utf-8") as fh:
            meta = json.load(fh)
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) else None


def _one_line(text: str) -> str:
    return " ".join(text.split())[:200]


def _write_bytes(path: str, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
