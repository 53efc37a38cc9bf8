"""The real BVH files of tests/data/: the copies listed in SOURCES.md, found before the shared folder."""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys

import pytest
import real_files
from conftest import DATA, NOT_COPIED, REAL_FILES, TESTS, shared


def listed_sha256() -> dict[str, str]:
    """{file name: SHA-256} from the list at the end of tests/data/SOURCES.md."""
    text = (DATA / "SOURCES.md").read_text(encoding="utf-8")
    block = text.split("## SHA-256", 1)[1]
    return {name: digest for digest, name in re.findall(r"^([0-9a-f]{64})  (\S+)$", block, re.MULTILINE)}


def test_every_copy_has_the_listed_sha256():
    listed = listed_sha256()
    on_disk = sorted(p.name for p in DATA.glob("*.bvh"))
    assert len(on_disk) == 9 and sorted(listed) == on_disk
    for name in on_disk:
        assert hashlib.sha256((DATA / name).read_bytes()).hexdigest() == listed[name], name


def test_non_commercial_files_are_not_copied():
    assert NOT_COPIED and not any((DATA / name).exists() for name in NOT_COPIED)
    assert set(NOT_COPIED) <= set(REAL_FILES)  # still parametrized (skipped where absent)


def test_data_first_then_shared_folder(tmp_path, monkeypatch):
    (tmp_path / "cmu_02_01_walk.bvh").write_text("not the copy\n")
    (tmp_path / "only_shared.bvh").write_text("x\n")
    monkeypatch.setattr(real_files, "SHARED_BVH", tmp_path)
    assert shared("cmu_02_01_walk.bvh") == DATA / "cmu_02_01_walk.bvh"
    assert shared("only_shared.bvh") == tmp_path / "only_shared.bvh"
    assert "only_shared.bvh" in real_files.real_names()
    with pytest.raises(pytest.skip.Exception, match=f"CC BY-NC.*put it in {re.escape(str(tmp_path))}"):
        shared("bandai_bow_old_001.bvh")


def test_shared_folder_from_the_environment(tmp_path):
    env = {**os.environ, "MOCAP_SHARED_BVH": str(tmp_path)}
    r = subprocess.run([sys.executable, "-c", "import real_files; print(real_files.SHARED_BVH)"], cwd=TESTS,
                       env=env, capture_output=True, text=True, check=True)
    assert r.stdout.strip() == str(tmp_path)
