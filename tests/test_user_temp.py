"""The private temporary folder of the compiled programs and the core locks
(``jaxgrasp.user_temp``): made 0700, mended when this user's folder is open to others,
refused when it is another user's or not a folder."""
from __future__ import annotations

import os
import stat
import tempfile

import pytest

from jaxgrasp.user_temp import private_temp_folder

pytestmark = pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX owners and modes")


@pytest.fixture
def temp_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return tmp_path


def _mode(p):
    return stat.S_IMODE(os.lstat(p).st_mode)


def test_a_new_folder_is_this_users_alone(temp_dir):
    folder = private_temp_folder("cores")
    assert folder == temp_dir / f"jaxgrasp-cores-{os.getuid()}" and _mode(folder) == 0o700
    assert private_temp_folder("cores") == folder  # found again


def test_a_folder_others_may_write_is_made_private_again(temp_dir):
    old = temp_dir / f"jaxgrasp-cores-{os.getuid()}"
    old.mkdir()
    old.chmod(0o775)  # as an earlier version made it under a umask of 002
    assert private_temp_folder("cores") == old and _mode(old) == 0o700


def test_a_link_or_a_file_is_refused(temp_dir):
    target = temp_dir / "elsewhere"
    target.mkdir(mode=0o700)
    (temp_dir / f"jaxgrasp-compiled-{os.getuid()}").symlink_to(target)
    assert private_temp_folder("compiled") is None
    (temp_dir / f"jaxgrasp-cores-{os.getuid()}").write_text("")
    assert private_temp_folder("cores") is None


@pytest.mark.skipif(os.getuid() != 0, reason="giving a folder to another user needs root")
def test_another_users_folder_is_refused(temp_dir):
    theirs = temp_dir / f"jaxgrasp-cores-{os.getuid()}"
    theirs.mkdir(mode=0o700)
    os.chown(theirs, 12345, 12345)
    assert private_temp_folder("cores") is None
