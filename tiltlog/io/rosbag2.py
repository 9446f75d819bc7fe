"""rosbag2 directories: ``metadata.yaml`` plus one or more ``.mcap`` files, read in order.

``ros2 bag record -s mcap`` writes a directory, not a file; with ``--max-bag-size`` /
``--max-bag-duration`` it splits the recording into ``NAME_0.mcap``, ``NAME_1.mcap``, ...
The order is the one ``metadata.yaml`` lists under ``relative_file_paths``; without a
metadata file (or with one that lists nothing), the ``.mcap`` files in natural name order.
Only the keys needed are read from the YAML (its ``relative_file_paths`` list and
``storage_identifier``), so no YAML library is needed.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from tiltlog.errors import LogFormatError

__all__ = ["bag_files", "bag_dir_files", "bag_storage", "is_bag_dir", "is_mcap_bag_dir", "listed_files"]


def is_bag_dir(path: str | os.PathLike) -> bool:
    """True for a directory holding a ``metadata.yaml`` or ``.mcap`` files."""
    p = Path(path)
    return p.is_dir() and ((p / "metadata.yaml").is_file() or any(p.glob("*.mcap")))


def bag_storage(path: str | os.PathLike) -> tuple[str | None, str | None]:
    """``(storage_identifier, compression_mode)`` from a bag directory's ``metadata.yaml`` (None: not said)."""
    meta = Path(path) / "metadata.yaml"
    if not meta.is_file():
        return None, None
    text = meta.read_text(encoding="utf-8", errors="replace")
    _, storage = _listed(text)
    mode = re.search(r"^\s*compression_mode:\s*['\"]?(\w*)", text, re.M)
    mode_text = mode.group(1).lower() if mode and mode.group(1) else None
    return storage, None if mode_text in (None, "", "none") else mode_text


def is_mcap_bag_dir(path: str | os.PathLike) -> bool:
    """True for a bag directory this module reads itself: MCAP storage, no file compression."""
    p = Path(path)
    if not p.is_dir():
        return False
    storage, mode = bag_storage(p)
    if (p / "metadata.yaml").is_file():
        return storage in ("mcap", None) and mode is None and (storage == "mcap" or any(p.glob("*.mcap")))
    return any(p.glob("*.mcap"))


def bag_dir_files(path: str | os.PathLike) -> list[Path]:
    """Every file of a bag directory that is part of the recording: ``metadata.yaml`` and each storage file
    it lists (or, without a list, every ``.mcap`` / ``.db3`` / compressed one in the directory)."""
    p = Path(path)
    meta = p / "metadata.yaml"
    listed = _listed(meta.read_text(encoding="utf-8", errors="replace"))[0] if meta.is_file() else []
    files = [p / f for f in listed] or sorted(
        (f for f in p.iterdir() if f.is_file() and re.search(r"\.(mcap|db3)(\.zstd)?$", f.name)),
        key=lambda f: _natural(f.name))
    return ([meta] if meta.is_file() else []) + [f for f in files if f != meta]


def _natural(name: str) -> list:
    return [int(x) if x.isdigit() else x for x in re.split(r"(\d+)", name)]


def _listed(text: str) -> tuple[list[str], str | None]:
    """``relative_file_paths`` items and ``storage_identifier`` of a rosbag2 metadata.yaml."""
    storage = re.search(r"^\s*storage_identifier:\s*['\"]?([\w.-]+)", text, re.M)
    files: list[str] = []
    m = re.search(r"^(\s*)relative_file_paths:\s*(\[.*\])?\s*$", text, re.M)
    if m is not None:
        if m.group(2):  # flow style: [a.mcap, b.mcap]
            files = [f.strip().strip("'\"") for f in m.group(2)[1:-1].split(",") if f.strip()]
        else:
            for line in text[m.end():].splitlines()[1:] if text[m.end():].startswith("\n") else []:
                item = re.match(r"^\s*-\s*(.+?)\s*$", line)
                if item is None:
                    if line.strip():
                        break
                    continue
                files.append(item.group(1).strip("'\""))
    return files, storage.group(1) if storage else None


def listed_files(metadata: str | os.PathLike) -> list[str]:
    """The ``relative_file_paths`` of a rosbag2 ``metadata.yaml`` (any storage); [] when unreadable."""
    try:
        return _listed(Path(metadata).read_text(encoding="utf-8", errors="replace"))[0]
    except OSError:
        return []


def bag_files(path: str | os.PathLike) -> list[Path]:
    """The ``.mcap`` files of a rosbag2 directory, in recording order.

    Raises
    ------
    LogFormatError
        The bag is stored as sqlite3 (``.db3``), a listed file is missing, or there are no ``.mcap`` files.
    """
    p = Path(path)
    meta = p / "metadata.yaml"
    listed, storage = _listed(meta.read_text(encoding="utf-8", errors="replace")) if meta.is_file() else ([], None)
    if storage is not None and storage != "mcap":
        raise LogFormatError(f"{path}: a rosbag2 with {storage} storage, which tiltlog does not read; convert it "
                             "with `rosbags-convert --src IN --dst OUT --dst-storage mcap` (pip install rosbags)")
    if listed:
        files = [p / f for f in listed]
        missing = [str(f.name) for f in files if not f.is_file()]
        if missing:
            raise LogFormatError(f"{path}: metadata.yaml lists {', '.join(missing)}, which is not in the directory")
        return files
    files = sorted(p.glob("*.mcap"), key=lambda f: _natural(f.name))
    if not files:
        raise LogFormatError(f"{path}: a directory without .mcap files (a rosbag2 directory holds "
                             "metadata.yaml and NAME_0.mcap, ...)")
    return files
