"""Model files: versioned npz containers of integer arrays with a JSON header, never pickled.

Layout: an npz (zip) archive whose member `header` is the UTF-8 JSON header as a uint8 array and
whose other members are integer arrays. The header holds

    {"format": "rhgn-model", "version": 1, ...model fields..., "arrays": {name: [dtype, shape]},
     "sha256": hex digest}

The digest covers the header without it (canonical JSON) and every array's name, dtype, shape
and bytes, so any change to the file after writing is caught; the zip's own CRCs catch damaged
members and a missing central directory catches truncation. Arrays are written in the smallest
integer dtype that holds them and read back as int64 (or as written, on request).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["FORMAT", "VERSION", "ModelFileError", "read_model", "write_model"]

FORMAT = "rhgn-model"
VERSION = 1
_ZIP_MAGIC = b"PK\x03\x04"
#: Limits checked against the zip's central directory before anything is decompressed: the
#: header member, and all members together (uncompressed). The shipped model is about 10 MB.
MAX_HEADER_BYTES = 1 << 20
MAX_MODEL_BYTES = 2 << 30
#: Room for the .npy preamble of a member beyond its array's bytes.
_NPY_PREAMBLE = 4096


class ModelFileError(ValueError):
    """A model file that cannot be used: missing, truncated, altered, of another format version
    or inconsistent. The message is one line: the file, then the problem."""


def write_model(path: str | os.PathLike, fields: Mapping[str, Any],
                arrays: Mapping[str, np.ndarray]) -> None:
    """Write `fields` (JSON-able) and integer `arrays` to `path` as a model file.

    Written to a temporary file beside `path` and renamed, so `path` is never half-written.
    """
    packed = {name: _smallest(np.asarray(a)) for name, a in arrays.items()}
    header = {"format": FORMAT, "version": VERSION, **fields,
              "arrays": {name: [a.dtype.str, list(a.shape)] for name, a in packed.items()}}
    header["sha256"] = _digest(header, packed)
    blob = np.frombuffer(json.dumps(header, sort_keys=True).encode(), dtype=np.uint8)
    path = os.fspath(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        with open(tmp, "wb") as f:  # a file object: np.savez would append ".npz" to a name
            np.savez_compressed(f, header=blob, **packed)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def read_model(path: str | os.PathLike,
               widen: bool = True) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read and check a model file: (header fields, arrays as int64; widen=False: in the
    signed dtype each was written in, a quarter of the memory for most).

    Checks, in order: readable zip archive; JSON header; format and version; the array list
    matches the header (names, dtypes, shapes); digest. Raises ModelFileError otherwise.
    """
    name = os.fspath(path)
    try:
        with open(name, "rb") as f:
            magic = f.read(4)
    except OSError as err:
        raise ModelFileError(f"{name}: cannot read ({err.strerror or err})") from None
    if magic != _ZIP_MAGIC:
        raise ModelFileError(f"{name}: not an R-HGN model file (not an npz archive)")
    sizes = _declared_sizes(name)
    try:
        with np.load(name, allow_pickle=False) as z:
            members = set(z.files)
            if "header" not in members:
                raise ModelFileError(f"{name}: not an R-HGN model file (no header)")
            if sizes.get("header.npy", 0) > MAX_HEADER_BYTES:
                raise ModelFileError(f"{name}: header member is larger than "
                                     f"{MAX_HEADER_BYTES >> 20} MiB")
            header = _parse_header(name, z["header"])
            declared = header["arrays"]
            if members - {"header"} != set(declared):
                raise ModelFileError(f"{name}: arrays {sorted(members - {'header'})} do not "
                                     f"match the header's {sorted(declared)}")
            _check_sizes(name, sizes, declared)
            arrays = {key: z[key] for key in declared}
    except ModelFileError:
        raise
    except Exception as err:  # noqa: BLE001 - a damaged archive fails in zipfile, zlib or numpy's
        # .npy parser with many exception types; this block only decodes the file.
        detail = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ModelFileError(f"{name}: damaged or truncated ({detail})") from None
    for key, (dtype, shape) in declared.items():
        a = arrays[key]
        if a.dtype.str != dtype or list(a.shape) != shape or a.dtype.kind not in "iu":
            raise ModelFileError(f"{name}: array {key}: {a.dtype.str} {list(a.shape)} does not "
                                 f"match the header's {dtype} {shape}")
    stored = header.pop("sha256")
    if _digest(header, arrays) != stored:
        raise ModelFileError(f"{name}: checksum mismatch (the file was altered after writing)")
    fields = {k: v for k, v in header.items() if k not in ("format", "version", "arrays")}
    if not widen:
        return fields, {key: a if a.dtype.kind == "i" else a.astype(np.int64)
                        for key, a in arrays.items()}
    return fields, {key: a.astype(np.int64) for key, a in arrays.items()}


def _declared_sizes(name: str) -> dict[str, int]:
    """Each member's uncompressed size as the zip's central directory declares it (zipfile
    never inflates a member past its declared size, so these bound the memory a read takes).
    Refuses an archive whose members together declare more than MAX_MODEL_BYTES."""
    import zipfile

    try:
        with zipfile.ZipFile(name) as zf:
            sizes = {info.filename: int(info.file_size) for info in zf.infolist()}
    except (zipfile.BadZipFile, OSError, ValueError) as err:
        raise ModelFileError(f"{name}: damaged or truncated ({err})") from None
    total = sum(sizes.values())
    if total > MAX_MODEL_BYTES:
        raise ModelFileError(f"{name}: members declare {total:,} bytes uncompressed, more than "
                             f"the {MAX_MODEL_BYTES >> 30} GiB limit")
    return sizes


def _check_sizes(name: str, sizes: Mapping[str, int], declared: Mapping[str, Any]) -> None:
    """Every member's declared size must fit the array the header says it holds."""
    for key, (dtype, shape) in declared.items():
        try:
            itemsize = np.dtype(dtype).itemsize
        except TypeError:
            raise ModelFileError(f"{name}: array {key}: {dtype!r} is not a dtype") from None
        need = itemsize * int(np.prod(shape, dtype=object)) + _NPY_PREAMBLE
        if sizes.get(f"{key}.npy", 0) > need:
            raise ModelFileError(f"{name}: array {key}: member declares {sizes[f'{key}.npy']:,} "
                                 f"bytes, more than its header's {dtype} {shape} needs")


def _parse_header(name: str, blob: np.ndarray) -> dict[str, Any]:
    if blob.dtype != np.uint8 or blob.ndim != 1:
        raise ModelFileError(f"{name}: header is not a byte string")
    try:
        header = json.loads(blob.tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ModelFileError(f"{name}: header is not JSON ({err})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ModelFileError(f"{name}: not an R-HGN model file (format is not {FORMAT!r})")
    version = header.get("version")
    if version != VERSION:
        raise ModelFileError(f"{name}: format version {version!r} is not supported (this rhgn "
                             f"reads version {VERSION})")
    declared = header.get("arrays")
    if not isinstance(header.get("sha256"), str) or not isinstance(declared, dict) or not all(
            isinstance(v, list) and len(v) == 2 and isinstance(v[0], str)
            and isinstance(v[1], list) and all(isinstance(n, int) for n in v[1])
            for v in declared.values()):
        raise ModelFileError(f"{name}: header lacks a valid array list and checksum")
    return header


def _digest(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256(json.dumps(header, sort_keys=True).encode())
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _smallest(a: np.ndarray) -> np.ndarray:
    """`a` (integers) in the smallest signed dtype that holds its values."""
    if a.dtype.kind not in "iu":
        raise TypeError(f"model arrays must be integers, not {a.dtype}")
    lo, hi = (int(a.min()), int(a.max())) if a.size else (0, 0)
    for dtype in (np.int8, np.int16, np.int32, np.int64):
        info = np.iinfo(dtype)
        if info.min <= lo and hi <= info.max:
            return np.ascontiguousarray(a, dtype=dtype)
    raise TypeError("model arrays must fit int64")


def check_label_weights(name: str, weights: Any, k: int) -> np.ndarray:
    """The header's ``label_weights`` as (k,) float64: k finite numbers >= 0, one positive."""
    if (not isinstance(weights, list) or len(weights) != k
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and np.isfinite(v) and v >= 0 for v in weights)
            or not any(v > 0 for v in weights)):
        raise ModelFileError(f"{name}: header: label_weights must be {k} numbers >= 0, "
                             "one of them positive")
    return np.asarray(weights, float)


def check_table(name: str, prefix: str, patterns: np.ndarray, count: np.ndarray, size: int,
                k: int, upper_codes: int | None = None) -> None:
    """One HGN's stored patterns (n, size) and label counts (n, k) as a model file holds them:
    shapes, counts >= 0 with one at least per pattern, the upper HGN's components in
    [0, upper_codes) (default k: label indices; k + 1 with the uncertain label k), codes below
    2**53. ModelFileError (one line) otherwise."""
    if patterns.ndim != 2 or patterns.shape[1] != size:
        raise ModelFileError(f"{name}: {prefix}_patterns: shape {patterns.shape} must "
                             f"be (n, {size})")
    if count.shape != (len(patterns), k):
        raise ModelFileError(f"{name}: {prefix}_counts: shape {count.shape} must be "
                             f"({len(patterns)}, {k})")
    if len(patterns) == 0 or (count < 0).any() or (count.sum(axis=1) < 1).any():
        raise ModelFileError(f"{name}: {prefix}_counts: every pattern needs counts >= 0 "
                             f"with at least one")
    codes = k if upper_codes is None else upper_codes
    if prefix == "upper" and ((patterns < 0) | (patterns >= codes)).any():
        raise ModelFileError(f"{name}: upper_patterns: components must be label "
                             f"indices in [0, {codes})")
    if np.abs(patterns).max() >= 2**53:
        raise ModelFileError(f"{name}: {prefix}_patterns: codes must be below 2**53")
