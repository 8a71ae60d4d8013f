"""numba for objchange's compiled loops (BING's grid NMS): ``njit`` with the machine code cached
in the user's cache folder, never beside the installed source."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar, cast

from objchange.core.user_dirs import cache_home


def numba_cache_dir(environ: Mapping[str, str] | None = None) -> Path | None:
    """The folder numba caches objchange's compiled functions in: ``$NUMBA_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/objchange/numba`` (``~/.cache/objchange/numba``); None when it cannot be
    created or written."""
    env = os.environ if environ is None else environ
    given = env.get("NUMBA_CACHE_DIR", "")
    folder = Path(given) if given else cache_home(env) / "objchange" / "numba"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return None
    return folder


F = TypeVar("F", bound=Callable[..., Any])


def njit(func: F) -> F:
    """``numba.njit(nogil=True)`` of ``func``, its machine code cached on disk in
    :func:`numba_cache_dir` (never beside the installed source, which may be read-only), or not
    cached at all when there is no such folder."""
    import numba

    folder = numba_cache_dir()
    if folder is None:
        return cast(F, numba.njit(nogil=True)(func))
    config = cast(Any, numba.config)  # CACHE_DIR is read once, when a cache locator is chosen
    saved = config.CACHE_DIR
    config.CACHE_DIR = str(folder)
    try:
        return cast(F, numba.njit(cache=True, nogil=True)(func))
    finally:
        config.CACHE_DIR = saved
