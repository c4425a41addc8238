"""A folder of the machine's temporary directory that only this user can write.

Ray workers keep two kinds of files there: compiled programs they load and run
(``ray_compiled``), and the lock files of the cores they claim (``core_claims``). Another
user's files must not be loaded as code, nor hold this user's locks, so the folder is made
0700 and refused when another user owns it or can write it.
"""
from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

__all__ = ["private_temp_folder"]


def private_temp_folder(purpose: str) -> Path | None:
    """``<temporary directory>/jaxgrasp-<purpose>-<uid>``, created 0700, or None where it
    cannot be made or is not this user's alone: owned by another user, not a folder, or a
    symbolic link. A folder of this user's that others may write (an earlier version made
    it under the user's umask) is made 0700 again."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    folder = Path(tempfile.gettempdir()) / f"jaxgrasp-{purpose}-{uid}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        st = folder.lstat()
        if not hasattr(os, "getuid"):
            return folder
        if st.st_uid != uid or not stat.S_ISDIR(st.st_mode):  # (lstat: a symbolic link is not a folder)
            return None
        if st.st_mode & 0o022:
            folder.chmod(0o700)
    except OSError:
        return None
    return folder
