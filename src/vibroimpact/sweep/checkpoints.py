"""Checkpoints: each finished chunk in ``<output>.parts/chunk-NNNNNN.npz`` (written atomically
by the parent process only), with the fingerprint that makes ``resume`` refuse to mix sweeps."""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from .._version import __version__
from ..io import atomic_write
from ..scene import scene_to_toml
from .spec import SweepSpec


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

    def __init__(self, directory: str, spec: SweepSpec, n_chunks: int):
        self.dir = directory
        self.meta = {"fingerprint": sweep_fingerprint(spec), "vibroimpact_version": __version__,
                     "sweep_file": spec.source, "chunks": n_chunks}

    def _chunk_path(self, cid: int) -> str:
        return os.path.join(self.dir, f"chunk-{cid:06d}.npz")

    def check(self, resume: bool) -> None:
        """Refuse to mix: an existing directory needs ``resume`` and a matching fingerprint."""
        if not os.path.isdir(self.dir):
            if os.path.exists(self.dir):
                raise ValueError(f"{self.dir}: exists and is not a checkpoint directory")
            return
        meta_path = os.path.join(self.dir, self.FINGERPRINT)
        chunks = [f for f in os.listdir(self.dir) if f.startswith("chunk-")]
        if not os.path.exists(meta_path):
            if chunks:
                raise ValueError(f"{self.dir}: checkpoints without {self.FINGERPRINT}; "
                                 "delete the directory to start over")
            return
        if not resume:
            raise ValueError(f"{self.dir}: checkpoints of an unfinished sweep exist; rerun with "
                             "--resume to continue it, or delete the directory to start over")
        try:
            with open(meta_path, encoding="utf-8") as fh:
                old = json.load(fh)
        except (OSError, ValueError) as err:
            raise ValueError(f"{meta_path}: unreadable ({err}); delete {self.dir} to start over") from None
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
        """Create the directory (and fingerprint) if needed; return the finished chunks."""
        os.makedirs(self.dir, exist_ok=True)
        meta_path = os.path.join(self.dir, self.FINGERPRINT)
        if not os.path.exists(meta_path):
            text = json.dumps(self.meta, indent=1).encode("utf-8")
            atomic_write(meta_path, lambda tmp: _write_bytes(tmp, text))
        done = {}
        for name in sorted(os.listdir(self.dir)):
            path = os.path.join(self.dir, name)
            if name.startswith(".tmp-"):
                os.remove(path)           # a write that a kill interrupted
            elif name.startswith("chunk-") and name.endswith(".npz"):
                try:
                    cid = int(name[6:-4])
                    with np.load(path, allow_pickle=False) as z:
                        done[cid] = {k: z[k] for k in z.files}
                except (OSError, ValueError) as err:
                    raise ValueError(f"{path}: unreadable checkpoint ({err}); delete it and "
                                     "resume again") from None
        return done

    def save(self, cid: int, arrays: dict) -> None:
        atomic_write(self._chunk_path(cid), lambda tmp: np.savez(tmp, **arrays), suffix=".npz")


def _write_bytes(path: str, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
