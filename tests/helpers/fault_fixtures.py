"""Real faults for tests: a read-only folder (a read-only bind mount as root, chmod otherwise) and a full disk (a small tmpfs, as root)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

FILLER = "filler"


def mount(*args: str) -> bool:
    return subprocess.run(["mount", *args], capture_output=True).returncode == 0


@pytest.fixture
def readonly(tmp_path):
    """(folder, fill): call fill(src) to put files there, then the folder turns read-only."""
    folder, source = tmp_path / "ro", tmp_path / "ro-source"
    folder.mkdir()
    source.mkdir()
    mounted = []

    def seal() -> Path:
        if os.geteuid() != 0:
            shutil.copytree(source, folder, dirs_exist_ok=True)
            for root, dirs, files in os.walk(folder):
                for name in dirs + files:
                    os.chmod(Path(root) / name, 0o555)
            folder.chmod(0o555)
        elif mount("--bind", str(source), str(folder)) and mount("-o", "remount,bind,ro", str(folder)):
            mounted.append(folder)
        else:
            # A missing capability, not a failure of saeda: said in the test report, never silent.
            pytest.skip("root here may not mount (no CAP_SYS_ADMIN): no way to make a read-only folder")
        return folder

    yield source, seal
    for m in mounted:
        mount_ok = subprocess.run(["umount", "--lazy", str(m)], capture_output=True).returncode == 0
        assert mount_ok


@pytest.fixture
def small_disk(tmp_path):
    """(folder, leave): a 2 MiB tmpfs; leave(n) fills it but for n bytes (root only, as full_disk)."""
    folder = tmp_path / "small"
    folder.mkdir()
    if os.geteuid() != 0 or not mount("-t", "tmpfs", "-o", "size=2m", "tmpfs", str(folder)):
        pytest.skip("a full disk needs a small tmpfs, which this user may not mount")

    def leave(free: int) -> None:
        (folder / FILLER).unlink(missing_ok=True)
        (folder / FILLER).write_bytes(b"\0" * (shutil.disk_usage(folder).free - free))

    yield folder, leave
    assert subprocess.run(["umount", "--lazy", str(folder)], capture_output=True).returncode == 0


@pytest.fixture
def full_disk(tmp_path):
    """A 1 MiB tmpfs, filled but for 16 KiB. Mounting it needs root with CAP_SYS_ADMIN (this
    project's machines and CI have it); elsewhere the test is reported as skipped, by name."""
    folder = tmp_path / "tiny"
    folder.mkdir()
    if os.geteuid() != 0 or not mount("-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder)):
        pytest.skip("a full disk needs a small tmpfs, which this user may not mount")
    (folder / FILLER).write_bytes(b"\0" * (shutil.disk_usage(folder).free - 16 * 1024))  # 16 KiB left
    yield folder
    assert subprocess.run(["umount", "--lazy", str(folder)], capture_output=True).returncode == 0
