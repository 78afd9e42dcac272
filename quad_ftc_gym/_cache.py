"""Where numba caches the compiled kernels: outside the package, keyed by the package's source.

numba's own cache invalidates a function when *its* file changes, not when a function it calls
from another file does (a law in ``controllers/`` inlines ``dynamics._affine``; ``rollout`` inlines
the laws), so an edit could silently run stale machine code. Keying the cache folder by a hash of
every source file of the package rules that out, and keeps compiled files out of the installed
package (a read-only site-packages, or a repo's tree). A ``NUMBA_CACHE_DIR`` set by the user wins.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def configure() -> Path | None:
    """Point numba's cache at ``<user cache>/quad_ftc_gym/numba/<source hash>``; call before any
    ``@njit(cache=True)`` of the package runs. Returns the folder (None: the user's setting)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    import numba

    package = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = base / "quad_ftc_gym" / "numba" / digest.hexdigest()[:16]
    numba.config.CACHE_DIR = str(folder)
    return folder
