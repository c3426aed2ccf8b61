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


#: Kernels called only from other compiled kernels: numba compiles them into their callers, so
#: their own dispatchers record no signature.
_INSIDE_KERNELS = {
    "desim.net.kernels._hop", "desim.net.kernels._route", "desim.sensing.kernels._assumed",
    "desim.sensing.pattern_kernels.pattern_network", "radio._wall_kernels._point_segment_sq",
    "behaviours._kernels.mb3_avoid", "behaviours._kernels._ward", "rhgn._kernels._compare",
    "rhgn._nearest._search", "rhgn._kernels._find_flat", "radio._kernels._weaker",
    "radio._wall_kernels._motion_distance", "radio._wall_kernels._link_loss",
    "rhgn._kernels._quantise_row", "rhgn._kernels._snap_row", "rhgn._kernels._mix",
    "rhgn._kernels._find_hashed", "rhgn._kernels._ids_row", "rhgn._kernels._compose_row",
    "rhgn._kernels._same_row", "rhgn._kernels._snap_value", "rhgn._kernels._snap_row_table",
    "rhgn._kernels._part", "rhgn._kernels.predict_rows",
}
#: `Observation.next_hops` is API for behaviours written by users; no shipped run calls it.
_NOT_ON_A_RUN = {"desim.net.kernels.next_hops"}


def _dispatchers() -> dict[str, object]:
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    import behaviours
    import desim
    import radio
    import rhgn

    found = {}
    for pkg in (desim, radio, behaviours, rhgn):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            module = importlib.import_module(info.name)
            for name, obj in vars(module).items():
                if isinstance(obj, CPUDispatcher) and obj.__module__ == info.name:
                    found[f"{info.name}.{name}"] = obj
    return found


def test_the_warm_up_reaches_every_kernel_a_run_calls(tmp_path, monkeypatch) -> None:
    """No kernel is left to compile silently in the middle of some later run: after the
    warm-up, every kernel a run can reach has a compiled signature in this process."""
    monkeypatch.setattr(jit, "compiled_stamp", lambda: tmp_path / "stamp")
    found = _dispatchers()
    assert _INSIDE_KERNELS | _NOT_ON_A_RUN <= set(found)   # the lists name real kernels
    jit.ensure_compiled(io.StringIO())
    unreached = sorted(name for name, d in found.items()
                       if not d.signatures and name not in _INSIDE_KERNELS | _NOT_ON_A_RUN)
    assert unreached == []
