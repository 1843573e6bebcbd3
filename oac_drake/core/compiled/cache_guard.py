"""Drops this package's numba cache when any kernel module's source has changed.

numba keys a cached kernel by the stamp of the file that defines it, not by
the files of the kernels it calls (its documented limitation: "changes in
symbols defined in another file are not detected"). Here the kernels call
across modules (``chain_kernels.evaluate_state`` calls
``constraint_kernels.evaluate_chain``), so an edited callee would leave its
callers' cache entries compiled against the old code: a wrong result or a
crash in a control step, not a recompile. An installed release replaces
every file and numba sees them all as new; an editable install, a
checkout that changes some of them, does not.

So the in-tree cache (``__pycache__`` beside the modules, where numba puts it
when it can write there and ``NUMBA_CACHE_DIR`` is unset) carries a digest of
the sources of ``oac_drake.core`` (the kernels, and the modules whose
constants they freeze, such as ``core.obstacles.MAX_LINKS``), and is emptied
of numba files when the digest differs. Other cache locations are numba's
own business.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

#: The file in the cache directory that holds the digest of the sources it was built from.
STAMP_NAME = "oac-drake-kernels.sha256"
_NUMBA_FILES = ("*.nbi", "*.nbc")


def source_digest(root: Path) -> str:
    """SHA-256 over the relative paths and contents of the ``*.py`` files under ``root``."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def clear_stale_cache(package: Path, sources: Path) -> bool:
    """Empties ``package/__pycache__`` of numba files built from other sources than ``sources``'.

    Does nothing when ``NUMBA_CACHE_DIR`` is set (numba caches elsewhere) or
    the package cannot be written to (numba then uses a user-wide cache).

    Args:
        package: the directory of the kernel modules.
        sources: the directory whose ``*.py`` files (recursively) the
            kernels depend on; it contains ``package``.

    Returns:
        Whether stale files were removed.
    """
    cache = package / "__pycache__"
    if os.environ.get("NUMBA_CACHE_DIR") or not os.access(package, os.W_OK):
        return False
    stamp = cache / STAMP_NAME
    digest = source_digest(sources)
    if not cache.exists():  # nothing cached yet: stamp what numba will build
        try:
            cache.mkdir(exist_ok=True)
            stamp.write_text(digest + "\n")
        except OSError:
            pass
        return False
    try:
        if stamp.read_text().strip() == digest:
            return False
    except OSError:
        pass  # no stamp yet: built by a version without one, or never
    removed = False
    for pattern in _NUMBA_FILES:
        for path in cache.glob(pattern):
            try:
                path.unlink()
                removed = True
            except OSError:
                pass  # another process got there first
    try:
        stamp.write_text(digest + "\n")
    except OSError:
        pass
    return removed
