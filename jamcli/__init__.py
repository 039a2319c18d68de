"""jamcli: vibrational physics of jammed disk packings (Schreck et al., PRL 2011) from the shell."""

import hashlib
import os
import sys
from pathlib import Path

__version__ = "0.3.0"


def kernel_tag(root=None):
    """12 hex digits hashing every physics source file (relative paths and bytes, the whole
    tree under ``root``, default this package's ``physics``): the key of the numba cache."""
    root = Path(root) if root is not None else Path(__file__).parent / "physics"
    h = hashlib.sha256(__version__.encode())
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:12]


def _use_keyed_numba_cache():
    """Point numba's on-disk cache at a directory keyed by ``kernel_tag``.

    numba invalidates a cached function only when its own file changes, not when a function
    it calls from another module does: after a ``git pull`` that edits a callee, a caller in an
    unchanged file would silently run the old compiled callee. Keying the whole cache by a hash
    of every physics source makes any change start a fresh cache. Respects a user's
    NUMBA_CACHE_DIR; tries the package's ``__pycache__``, then $XDG_CACHE_HOME/jamcli.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    tag = f"numba-{kernel_tag()}"
    bases = [Path(__file__).parent / "__pycache__"]
    try:
        bases.append(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "jamcli")
    except RuntimeError:  # no home directory
        pass
    for base in bases:
        d = base / tag
        try:
            d.mkdir(parents=True, exist_ok=True)
            if not os.access(d, os.W_OK):
                continue
        except OSError:
            continue
        os.environ["NUMBA_CACHE_DIR"] = str(d)
        if "numba" in sys.modules:  # numba read its config already: update it too
            sys.modules["numba"].core.config.CACHE_DIR = str(d)
        return


_use_keyed_numba_cache()
