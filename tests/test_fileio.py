"""atomic_write: permissions kept, temporaries of killed writers cleaned, live ones left."""
import os
import stat
import subprocess
import sys
import time

import pytest

from gaitkit.fileio import NEW_FILE_MODE, atomic_write, remove_stale_temporaries

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX modes and locks")


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def test_a_rewritten_file_keeps_its_mode(tmp_path):
    path = tmp_path / "run.sh"
    with atomic_write(path, "w") as f:
        f.write("echo one\n")
    assert _mode(path) == NEW_FILE_MODE
    os.chmod(path, 0o750)
    with atomic_write(path, "w") as f:
        f.write("echo two\n")
    assert _mode(path) == 0o750
    assert path.read_text() == "echo two\n"


def _age(path, seconds):
    old = time.time() - seconds
    os.utime(path, (old, old))


def test_temporaries_left_by_a_killed_writer_are_removed_by_the_next_write(tmp_path):
    path = tmp_path / "hmmdefs"
    # a writer killed with SIGKILL inside atomic_write cannot clean up
    code = ("import os, sys\nfrom gaitkit.fileio import atomic_write\n"
            "with atomic_write(sys.argv[1], 'w') as f:\n"
            "    f.write('half')\n    f.flush()\n    os.kill(os.getpid(), 9)\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([sys.executable, "-c", code, str(path)], env=env)
    assert proc.returncode == -9
    orphans = [p for p in tmp_path.iterdir() if p.name.startswith(".hmmdefs.")]
    assert len(orphans) == 1 and orphans[0].suffix == ".tmp"
    other = tmp_path / ".macros.abc123.tmp"      # another target's: not ours to remove
    other.write_text("x")
    for p in (orphans[0], other):
        _age(p, 60)
    with atomic_write(path, "w") as f:
        f.write("whole")
    assert path.read_text() == "whole"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".macros.abc123.tmp", "hmmdefs"]


def test_a_live_writers_temporary_is_left_alone(tmp_path):
    path = tmp_path / "proto"
    with atomic_write(path, "w") as f:
        f.write("live")
        f.flush()
        (mine,) = [p for p in tmp_path.iterdir() if p.name.startswith(".proto.")]
        _age(mine, 60)
        # a second writer of the same file, in another process, while the
        # first still holds its lock
        code = ("import sys\nfrom gaitkit.fileio import remove_stale_temporaries\n"
                "print(len(remove_stale_temporaries(sys.argv[1])))\n")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
        out = subprocess.run([sys.executable, "-c", code, str(path)], env=env,
                             capture_output=True, text=True, check=True).stdout
        assert out.strip() == "0" and mine.exists()
    assert path.read_text() == "live"


def test_a_fresh_unlocked_temporary_is_not_yet_stale(tmp_path):
    path = tmp_path / "vFloors"
    fresh = tmp_path / ".vFloors.k2j4h1.tmp"
    fresh.write_text("just made")
    assert remove_stale_temporaries(path) == []
    _age(fresh, 11)
    assert remove_stale_temporaries(path) == [str(fresh)]
    assert not fresh.exists()
