"""``ManifestRecords``: an OR-C2P manifest's records read from the file when asked, not held in memory.

Opening it reads the manifest once, checking every record (:mod:`wild_drive.data.manifest_check`; a fault names
``file:line``) and keeping only where each line starts and ends (two int64 per record) and the set of sequences
the records name. ``records[i]`` reads and parses line ``i`` again; iteration streams the file. So a dataset's memory
does not grow with its manifest, and a DataLoader worker (forked or spawned) shares nothing but the offsets.

The file's identity (inode, size, modification time) is taken at opening; a read that finds another file at the
path (the manifest rebuilt since) is refused rather than served from the wrong offsets.
"""

from __future__ import annotations

import json
import os
from array import array
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np


def _identity(path: Path) -> tuple[int, int, int]:
    stat = path.stat()
    return stat.st_ino, stat.st_size, stat.st_mtime_ns


class ManifestRecords(Sequence):
    """The records of one manifest, by index or in order; ``sequences`` the ``(split, sequence)`` pairs they name."""

    def __init__(self, path: str | Path) -> None:
        from wild_drive.data.manifest_check import check_record

        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(
                f"OR-C2P manifest {self.path} does not exist (build it with `python -m wild_drive.build`)"
            )
        starts, ends, sequences = array("q"), array("q"), set()  # 8 bytes an entry, no int objects
        with self.path.open("rb") as fh:
            self._identity = _identity(self.path)
            offset = 0
            for lineno, line in enumerate(fh, 1):
                begin, offset = offset, offset + len(line)
                if not line.strip():
                    continue
                try:
                    record = json.loads(line)
                except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                    raise ValueError(f"{self.path}:{lineno}: not a JSON record ({exc})") from None
                check_record(record, f"{self.path}:{lineno}")
                starts.append(begin)
                ends.append(offset)
                sequences.add((record["split"], record["sequence"]))
        self._spans = np.stack(
            [np.frombuffer(starts, dtype=np.int64), np.frombuffer(ends, dtype=np.int64)], axis=1
        )  # (N, 2)
        self.sequences = frozenset(sequences)
        self._fh, self._pid = None, None

    def __len__(self) -> int:
        return len(self._spans)

    def _file(self):
        if self._fh is None or self._pid != os.getpid():  # a forked worker opens its own (no shared file position)
            if _identity(self.path) != self._identity:
                raise RuntimeError(f"{self.path} changed since it was opened (rebuilt?): open the dataset again")
            self._fh, self._pid = self.path.open("rb"), os.getpid()
        return self._fh

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        index = int(index)
        if not -len(self) <= index < len(self):
            raise IndexError(f"record {index} of {len(self)} in {self.path}")
        start, end = self._spans[index]
        fh = self._file()
        fh.seek(int(start))
        return json.loads(fh.read(int(end - start)))

    def __iter__(self) -> Iterator[dict]:
        fh = self._file()
        fh.seek(0)
        for start, end in self._spans:
            fh.seek(int(start))
            yield json.loads(fh.read(int(end - start)))

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_fh": None, "_pid": None}  # a spawned worker reopens the file

    def __del__(self) -> None:
        if getattr(self, "_fh", None) is not None and self._pid == os.getpid():
            self._fh.close()
