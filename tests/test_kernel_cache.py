"""planner.solvers.kernel_cache: numba's cached kernels follow every source they are
compiled from, not just their own file."""

from __future__ import annotations

from pathlib import Path

import planner.solvers
from planner.solvers import kernel_cache


def _setup(tmp_path: Path) -> tuple[list[Path], Path]:
    src = tmp_path / "src"
    src.mkdir()
    paths = [src / "env.py", src / "tabular.py"]
    paths[0].write_text("HELPER = 1\n")
    paths[1].write_text("KERNEL = 2\n")
    cache = tmp_path / "cache"
    cache.mkdir()
    for name in ("tabular.learn-112.py311.nbi", "tabular.learn-112.py311.1.nbc",
                 "env.turn_cos-64.py311.nbi", "other.kernel-1.py311.nbi", "tabular.txt"):
        (cache / name).write_text("x")
    return paths, cache


def _left(cache: Path) -> set[str]:
    return {f.name for f in cache.iterdir()}


def test_a_change_to_a_helper_drops_the_kernels_compiled_with_it(tmp_path: Path) -> None:
    paths, cache = _setup(tmp_path)
    prefixes = ["env", "tabular"]
    # no stamp yet (a cache of unknown sources): ours dropped, the rest kept, stamped
    assert kernel_cache.clear_stale(paths, [cache], prefixes)
    stamp = cache / kernel_cache.STAMP_NAME
    assert _left(cache) == {"other.kernel-1.py311.nbi", "tabular.txt", stamp.name}
    assert stamp.read_text() == kernel_cache.sources_digest(paths)
    # compiled again, nothing changed: kept
    (cache / "tabular.learn-112.py311.nbi").write_text("y")
    assert not kernel_cache.clear_stale(paths, [cache], prefixes)
    assert "tabular.learn-112.py311.nbi" in _left(cache)
    # the helper edited, the kernel's own file not (numba would keep the kernel): dropped
    paths[0].write_text("HELPER = 3\n")
    assert kernel_cache.clear_stale(paths, [cache], prefixes)
    assert "tabular.learn-112.py311.nbi" not in _left(cache)
    assert not kernel_cache.clear_stale(paths, [cache], prefixes)
    assert not [f for f in _left(cache) if f.startswith(".")]  # no temporary stamp left


def test_a_source_it_cannot_read_leaves_the_cache_alone(tmp_path: Path) -> None:
    paths, cache = _setup(tmp_path)
    before = _left(cache)
    assert not kernel_cache.clear_stale([*paths, tmp_path / "gone.py"], [cache], ["tabular"])
    assert _left(cache) == before


def test_the_package_stamps_numbas_cache_of_its_kernels() -> None:
    # importing planner.solvers ran refresh(): each of numba's folders for its kernels
    # holds the digest of the kernels' sources
    modules = planner.solvers.KERNEL_MODULES
    folders = kernel_cache.cache_dirs(modules)
    assert folders
    digest = kernel_cache.sources_digest([Path(str(m.__file__)) for m in modules])
    for folder in folders:
        assert (folder / kernel_cache.STAMP_NAME).read_text() == digest


def test_uncompiled_counts_the_kernels_numba_has_no_copy_of(tmp_path: Path) -> None:
    import importlib.util

    source = tmp_path / "tiny_kernels.py"
    source.write_text("from numba import njit\n\n\n@njit(cache=True)\n"
                      "def twice(x):\n    return 2 * x\n")
    spec = importlib.util.spec_from_file_location("tiny_kernels", source)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert kernel_cache.uncompiled([module.twice]) == 1  # never compiled
    assert module.twice(21) == 42  # compiled and cached
    assert kernel_cache.uncompiled([module.twice]) == 0
    (folder,) = kernel_cache.cache_dirs([module])  # __pycache__, or NUMBA_CACHE_DIR's
    assert any(f.name.startswith("tiny_kernels.twice") for f in folder.iterdir())
    assert kernel_cache.uncompiled([len]) == 0  # not a numba kernel: it cannot tell
