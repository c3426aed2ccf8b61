"""An RHGN to and from its model file (the container format is rhgn.modelfile's).

`save_rhgn` writes each part's distinct sub-patterns, in id order, with their label counts, and
the upper HGN's; `load_rhgn` stores them again, which gives the same GNs, entries and ids (an
HGN's memory is a deterministic function of the distinct patterns it stored, in the order first
stored), then checks every table (rhgn.modelfile.check_table).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .hgn import _smallest
from .modelfile import (
    ModelFileError,
    check_label_weights,
    check_table,
    read_model,
    write_model,
)

__all__ = ["load_rhgn", "save_rhgn"]


def save_rhgn(model: Any, path: str | os.PathLike) -> None:
    """`RHGN.save`."""
    if not model._fitted:
        raise ValueError("RHGN is not trained: nothing to save")
    header = {"labels": list(model._labels), "parts": [list(p) for p in model._parts],
              "mode": model._mode}
    if model._compose != "upper":
        header["compose"] = model._compose
    if model._partial != "mean":
        header["partial"] = model._partial
    if not (model._weights == 1.0).all():
        header["label_weights"] = [float(v) for v in model._weights]
    if model._coarse:
        header["quanta"] = list(model.quanta)
    if any(model._uncertain):
        header["uncertain"] = list(model._uncertain)
    arrays = {}
    for i, (hgn, counts) in enumerate(zip(model._hgns, model._counts)):
        arrays[f"part{i}_patterns"] = hgn._table()
        arrays[f"part{i}_counts"] = np.asarray(counts)
    arrays["upper_patterns"] = model._upper._table()
    arrays["upper_counts"] = model._upper_counts
    write_model(path, header, arrays)


def load_rhgn(cls: Any, path: str | os.PathLike, mode: str | None, cache_size: int) -> Any:
    """`RHGN.load`."""
    header, arrays = read_model(path, widen=False)
    name = os.fspath(path)
    try:
        model = cls(header["labels"], header["parts"], header["mode"] if mode is None else mode,
                    cache_size, header.get("compose", "upper"), header.get("quanta"),
                    header.get("partial", "mean"), header.get("uncertain"))
    except KeyError as err:
        raise ModelFileError(f"{name}: header: missing {err}") from None
    except (ValueError, TypeError) as err:
        raise ModelFileError(f"{name}: header: {err}") from None
    k = len(model._labels)
    model._weights = check_label_weights(name, header.get("label_weights", [1.0] * k), k)
    sources = [(f"part{i}", h, len(p)) for i, (h, p) in enumerate(zip(model._hgns,
                                                                      model._parts))]
    sources.append(("upper", model._upper, len(model._parts)))
    expected = {f"{prefix}_{kind}" for prefix, *_ in sources for kind in ("patterns", "counts")}
    if set(arrays) != expected:
        missing, extra = sorted(expected - set(arrays)), sorted(set(arrays) - expected)
        raise ModelFileError(f"{name}: arrays missing {missing} or unexpected {extra} for "
                             f"{len(model._parts)} parts")
    counts = []
    for prefix, hgn, size in sources:
        # Popped, so the file's arrays are freed as their HGNs take them rather than held
        # through `_finish` (the load's peak memory: docs/performance.md).
        patterns, count = arrays.pop(f"{prefix}_patterns"), arrays.pop(f"{prefix}_counts")
        check_table(name, prefix, patterns, count, size, k, k + any(model._uncertain))
        try:
            ids = hgn._store_codes(patterns)
        except ValueError as err:
            raise ModelFileError(f"{name}: {prefix}_patterns: {err}") from None
        if len(hgn) != len(patterns):  # distinct rows get the ids 0, 1, ... in row order
            raise ModelFileError(f"{name}: {prefix}_patterns: repeated patterns")
        assert (ids == np.arange(len(patterns))).all()
        hgn._table()  # the compact table now, before the next file array is stored
        counts.append(_smallest(count))
        del patterns, count
    model._counts = counts[:-1]
    model._upper_counts = counts[-1]
    model._finish()
    return model
