"""The numba cache guard: stale kernel caches go when any source they depend on changes."""

from __future__ import annotations

from pathlib import Path

import pytest

from oac_drake.core.compiled.cache_guard import STAMP_NAME, clear_stale_cache, source_digest


@pytest.fixture
def package(tmp_path, monkeypatch) -> Path:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root = tmp_path / "core"
    (root / "compiled").mkdir(parents=True)
    (root / "constants.py").write_text("MAX_LINKS = 64\n")
    (root / "compiled" / "kernels.py").write_text("def f(): pass\n")
    return root


def _cache_files(cache: Path) -> list[str]:
    for name in ("kernels.f-1.py311.nbi", "kernels.f-1.py311.1.nbc", "kernels.cpython-311.pyc"):
        (cache / name).write_bytes(b"x")
    return sorted(p.name for p in cache.iterdir())


def test_a_cold_cache_is_stamped_and_kept(package):
    compiled = package / "compiled"
    assert not clear_stale_cache(compiled, package)
    stamp = compiled / "__pycache__" / STAMP_NAME
    assert stamp.read_text().strip() == source_digest(package)
    _cache_files(compiled / "__pycache__")
    assert not clear_stale_cache(compiled, package)  # what numba built is kept
    assert len(list((compiled / "__pycache__").glob("*.nb?"))) == 2


@pytest.mark.parametrize("edited", ["constants.py", "compiled/kernels.py", "compiled/new.py"])
def test_an_edited_source_drops_every_numba_file_and_only_those(package, edited):
    compiled, cache = package / "compiled", package / "compiled" / "__pycache__"
    clear_stale_cache(compiled, package)
    _cache_files(cache)
    (package / edited).write_text("MAX_LINKS = 128\n")  # a callee or a frozen constant
    assert clear_stale_cache(compiled, package)
    assert sorted(p.name for p in cache.iterdir()) == ["kernels.cpython-311.pyc", STAMP_NAME]
    assert (cache / STAMP_NAME).read_text().strip() == source_digest(package)


def test_a_cache_without_a_stamp_is_not_trusted(package):
    cache = package / "compiled" / "__pycache__"
    cache.mkdir()
    _cache_files(cache)
    assert clear_stale_cache(package / "compiled", package)
    assert not list(cache.glob("*.nb?"))


def test_a_cache_elsewhere_is_left_to_numba(package, monkeypatch, tmp_path):
    cache = package / "compiled" / "__pycache__"
    cache.mkdir()
    _cache_files(cache)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert not clear_stale_cache(package / "compiled", package)
    assert len(list(cache.glob("*.nb?"))) == 2
