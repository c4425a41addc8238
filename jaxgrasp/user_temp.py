"""A folder of the machine's temporary directory that only this user can write.

Ray workers keep two kinds of files there: compiled programs they load and run
(``ray_compiled``), and the lock files of the cores they claim (``core_claims``). Another
user's files must not be loaded as code, nor hold this user's locks, so the folder is made
0700 and refused when another user owns it or can write it.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["private_temp_folder"]


def private_temp_folder(purpose: str) -> Path | None:
    """``<temporary directory>/jaxgrasp-<purpose>-<uid>``, created 0700, or None where it
    cannot be made or is not this user's alone (owned by another user, writable by others,
    not a folder, or a symbolic link)."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    folder = Path(tempfile.gettempdir()) / f"jaxgrasp-{purpose}-{uid}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        st = folder.lstat()
    except OSError:
        return None
    if hasattr(os, "getuid") and (st.st_uid != uid or st.st_mode & 0o022 or not folder.is_dir() or folder.is_symlink()):
        return None
    return folder
