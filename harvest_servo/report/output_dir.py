"""Atomic output directories: results are written into a temporary directory beside the target and renamed into
place at the end, so that a reader never sees half a result and an interrupted run leaves the previous one whole.

>>> with AtomicOutputDir(Path("out/run1")) as tmp:   # doctest: +SKIP
...     (tmp / "metrics.json").write_text("{}")
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from types import TracebackType


class AtomicOutputDir:
    """A staging directory ``.<name>.tmp-XXXX`` beside ``target`` (same file system, so the final rename is
    atomic).

    :meth:`open` creates the missing parents and the staging directory (raises ``OSError`` if it cannot, before
    any work is done). On a normal exit from the ``with`` block the staging directory replaces ``target``: the
    previous ``target`` is moved aside to ``.<name>.old-XXXX``, the staging directory is renamed to ``target`` and
    only then is the old one deleted (if the second rename fails, the old one is put back). On any exception,
    ``KeyboardInterrupt`` included, the staging directory and the parents this object created are removed and
    ``target`` is left as it was.
    """

    def __init__(self, target: Path | str) -> None:
        self.target = Path(os.path.abspath(os.path.expanduser(str(target))))
        self.staging: Path | None = None
        self._created: list[Path] = []

    def open(self) -> Path:
        """Create the parents and the staging directory; returns the staging directory."""
        if self.staging is not None:
            return self.staging
        if self.target.exists() and not self.target.is_dir():
            raise NotADirectoryError(f"{self.target} is an existing file, not a directory")
        missing = []
        d = self.target.parent
        while not d.exists():
            missing.append(d)
            d = d.parent
        try:
            for m in reversed(missing):
                m.mkdir()
                self._created.append(m)
            self.staging = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.tmp-", dir=self.target.parent))
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.staging, 0o777 & ~umask)  # mkdtemp makes it private; results are ordinary files
        except BaseException:
            self._discard()
            raise
        return self.staging

    def __enter__(self) -> Path:
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None:
            self._discard()
            return
        try:
            self._commit()
        except BaseException:
            self._discard()
            raise

    def _commit(self) -> None:
        assert self.staging is not None
        parent = self.target.parent
        if self.target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.old-", dir=parent))
            os.replace(self.target, old)  # onto an empty directory: allowed, atomic
            try:
                os.replace(self.staging, self.target)
            except BaseException:
                os.replace(old, self.target)
                raise
            self.staging = None
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(self.staging, self.target)
            self.staging = None
        self._created = []

    def _discard(self) -> None:
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        for d in reversed(self._created):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if still empty
        self._created = []


__all__ = ["AtomicOutputDir"]
