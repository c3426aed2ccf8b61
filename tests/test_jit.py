"""The first run of an install compiles every kernel once and says so in one line."""

from __future__ import annotations

import io

import pytest

from desim.core import jit


def test_first_run_compiles_once_with_one_line_then_never_again(tmp_path, monkeypatch) -> None:
    stamp = tmp_path / "desim-compiled-x"
    monkeypatch.setattr(jit, "compiled_stamp", lambda: stamp)
    monkeypatch.setattr(jit, "WARM_UP", (("env-2.2", "mb1"),))
    first, second = io.StringIO(), io.StringIO()
    assert jit.ensure_compiled(first) is True
    lines = first.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith("desim: compiling kernels, once per install, ~")
    assert stamp.exists()
    assert jit.ensure_compiled(second) is False and second.getvalue() == ""


def test_the_stamp_lives_beside_the_kernel_cache_and_names_the_sources() -> None:
    from desim.core import kernels
    from desim.core.runner import source_digest

    stamp = jit.compiled_stamp()
    if stamp is None:
        pytest.skip("numba caching is disabled in this environment (no cache directory)")
    assert str(stamp.parent) == str(kernels.move_agents._cache._cache_path)
    assert stamp.name == f"desim-compiled-{source_digest()[:12]}"


def test_the_compile_time_is_logged(tmp_path, monkeypatch, caplog) -> None:
    """`desim -v` shows compile times: the jit logger reports the seconds at INFO."""
    monkeypatch.setattr(jit, "compiled_stamp", lambda: tmp_path / "stamp")
    monkeypatch.setattr(jit, "WARM_UP", (("env-2.2", "mb1"),))
    with caplog.at_level("INFO", logger="desim.core.jit"):
        jit.ensure_compiled(io.StringIO())
    assert any(r.name == "desim.core.jit" and "kernels compiled in" in r.getMessage()
               for r in caplog.records)
