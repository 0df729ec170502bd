"""Where numba caches the kernels when the package folder is read-only."""

from __future__ import annotations

from pathlib import Path

import numba
import pytest

from intermittent_env._numba_cache import configure_numba_cache


@pytest.fixture
def restore_cache_dir():
    before = numba.config.CACHE_DIR
    yield
    numba.config.CACHE_DIR = before


def test_writable_package_keeps_numba_default(tmp_path: Path, restore_cache_dir,
                                              monkeypatch) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    before = numba.config.CACHE_DIR
    assert configure_numba_cache(tmp_path / "pkg") is None
    assert before == numba.config.CACHE_DIR


def test_read_only_package_caches_in_the_user_cache(tmp_path: Path, restore_cache_dir,
                                                    monkeypatch) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    blocker = tmp_path / "a-file"
    blocker.write_text("")  # a package "folder" under a file can never be written
    folder = configure_numba_cache(blocker / "pkg")
    assert folder == tmp_path / "cache" / "intermittent-mas" / "numba"
    assert str(folder) == numba.config.CACHE_DIR


def test_user_setting_wins(tmp_path: Path, restore_cache_dir, monkeypatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert configure_numba_cache(blocker / "pkg") is None
