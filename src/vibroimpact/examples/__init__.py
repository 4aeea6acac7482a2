"""The scene and sweep files shipped with the package: the paper's scenes (``paper/``), the
example scenes and the example sweeps, installed as package data so that ``reproduce`` and
``vibroimpact simulate free_vibration`` work from a wheel as well as from a checkout.

An example's name is its path below this folder without ``.toml`` (``free_vibration``,
``paper/free_impulse``); its file starts with a one-line comment that describes it.

    names()                  the shipped names, sorted
    path(name)               the file of one (``name`` with or without ``.toml``)
    describe(name)           the first line of its description comment
    resolve(file_or_name)    an existing file as given, else the shipped example of that name
    copy(names, folder)      copies to edit; refuses to overwrite
"""

from __future__ import annotations

import os
import shutil
from importlib import resources
from pathlib import Path

SUFFIX = ".toml"


def folder() -> Path:
    """The folder holding the shipped files (the package's own, so a filesystem install:
    a wheel or a checkout, not a zip)."""
    return Path(os.fspath(resources.files(__name__)))


def names() -> list[str]:
    """Every shipped example's name, sorted (``paper/...`` after the top-level ones)."""
    root = folder()
    found = [p.relative_to(root).with_suffix("").as_posix() for p in root.rglob("*" + SUFFIX)]
    return sorted(found, key=lambda n: (n.count("/"), n))


def _known(name: str) -> Path | None:
    """The file of a shipped example, or None."""
    stem = name[:-len(SUFFIX)] if name.endswith(SUFFIX) else name
    if stem not in names():
        return None
    return folder() / (stem + SUFFIX)


def path(name: str) -> Path:
    """The file of the shipped example ``name`` (with or without ``.toml``)."""
    found = _known(str(name))
    if found is None:
        raise ValueError(f"example {name!r}: not a shipped example (known: {', '.join(names())})")
    return found


def describe(name: str) -> str:
    """The first line of the example's description comment, without the ``#``."""
    first = path(name).read_text().splitlines()[0]
    return first.lstrip("#").strip()


def resolve(file_or_name, what: str = "scene") -> str:
    """What a command that reads a scene or sweep file reads: an existing path as given (it
    wins over a shipped name), else the shipped example of that name; otherwise the
    file-not-found error, listing the shipped names."""
    text = os.fspath(file_or_name)
    if os.path.exists(text):
        return text
    found = _known(text)
    if found is not None:
        return os.fspath(found)
    raise ValueError(f"{text}: {what} file not found, and not a shipped example "
                     f"(known: {', '.join(names())})")


def copy(chosen, out_dir) -> list[Path]:
    """Copy the named examples (all when ``chosen`` is empty) into ``out_dir`` (created if
    missing; ``paper/`` examples keep their subfolder) for editing.  Every name is checked,
    and no existing file is overwritten, before anything is copied."""
    chosen = list(dict.fromkeys(chosen)) or names()
    sources = [path(name) for name in chosen]
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"-o {out_dir}: is a file, expected a folder")
    targets = [out / src.relative_to(folder()) for src in sources]
    for target in targets:
        if target.exists():
            raise ValueError(f"{target}: already exists; not overwritten "
                             "(remove it or copy into another folder)")
    written = []
    for src, target in zip(sources, targets):
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, target)
        written.append(target)
    return written
