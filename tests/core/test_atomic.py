import os

import pytest

from stella_bench.data._atomic import atomic_path, atomic_write_text


def test_success_replaces_the_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "sub" / "f.txt"
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert os.listdir(target.parent) == ["f.txt"]


def test_failure_keeps_the_old_file_and_removes_the_temporary(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["f.txt"]


def test_temporary_is_hidden_beside_the_target_and_gets_normal_permissions(tmp_path):
    target = tmp_path / "f.h5"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".f.h5.") and tmp.suffix == ".part"
        tmp.write_text("x")
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_target_that_cannot_be_created_is_named_not_the_temporary_file(tmp_path):
    from faults import unwritable_folder

    target = unwritable_folder(tmp_path).parent / "x.csv"
    with pytest.raises(OSError) as info, atomic_path(target) as tmp:
        tmp.write_text("never")
    assert info.value.filename == str(target) and ".part" not in str(info.value)
