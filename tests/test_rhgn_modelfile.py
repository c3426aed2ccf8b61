"""Tests for rhgn/modelfile.py and RHGN.save/load: round trip and refusal of bad files."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rhgn import RHGN, ModelFileError

LABELS = ["1.1", "1.2", "2.1"]
PARTS = [[0, 1, 2], [3, 4], [5, 6, 7, 8]]


def _train(mode: str = "exact") -> RHGN:
    rng = np.random.default_rng(11)
    x = np.round(rng.integers(0, 3, size=(300, 9)) * 0.7, 1)
    y = rng.choice(LABELS, size=300)
    return RHGN(LABELS, parts=PARTS, mode=mode).fit(x, y)


def _queries() -> np.ndarray:
    rng = np.random.default_rng(12)
    return np.round(rng.integers(0, 4, size=(400, 9)) * 0.7, 1)


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> tuple[RHGN, Path]:
    model = _train()
    path = tmp_path_factory.mktemp("models") / "model.rhgn"
    model.save(path)
    return model, path


def _rewrite(src: Path, dst: Path, member: str, change) -> None:
    """Copy the archive src to dst with one .npy member's array replaced by change(array)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == member + ".npy":
                buf = io.BytesIO()
                np.save(buf, change(np.load(io.BytesIO(data), allow_pickle=False)))
                data = buf.getvalue()
            zout.writestr(info.filename, data)


def _header(array: np.ndarray) -> dict:
    return json.loads(array.tobytes().decode())


def _with_header(change):
    def rewrite(array: np.ndarray) -> np.ndarray:
        header = _header(array)
        change(header)
        return np.frombuffer(json.dumps(header, sort_keys=True).encode(), dtype=np.uint8)
    return rewrite


def _refused(path: Path, match: str) -> None:
    with pytest.raises(ModelFileError, match=match) as err:
        RHGN.load(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(str(path) + ": ")


@pytest.mark.parametrize("mode", ["exact", "nearest"])
def test_save_load_gives_identical_predictions(tmp_path, mode):
    """A loaded model predicts exactly as the saved one, in both modes, misses included."""
    model = _train(mode)
    path = tmp_path / "model.rhgn"
    model.save(path)
    loaded = RHGN.load(path)
    assert (loaded.labels, loaded.parts, loaded.mode) == (model.labels, model.parts, model.mode)
    a, fa = model.predict_proba_many(_queries())
    b, fb = loaded.predict_proba_many(_queries())
    assert np.array_equal(a, b, equal_nan=True) and np.array_equal(fa, fb)
    if mode == "exact":
        assert fa.any() and not fa.all()  # both paths exercised
    sa, sb = model.stats(), loaded.stats()
    assert [(p.values, p.gns, p.entries) for p in sa.parts] == [
        (p.values, p.gns, p.entries) for p in sb.parts]


def test_load_can_choose_the_mode(saved):
    """The trained memory serves both modes: load(mode="nearest") predicts every pattern."""
    _, path = saved
    near = RHGN.load(path, mode="nearest")
    assert near.mode == "nearest" and not near.predict_proba_many(_queries())[1].any()


def test_the_file_is_plain_integer_data(saved):
    """The archive holds a JSON header and integer arrays only; np.load needs no pickle."""
    _, path = saved
    with np.load(path, allow_pickle=False) as z:
        header = _header(z["header"])
        assert (header["format"], header["version"]) == ("rhgn-model", 1)
        assert header["labels"] == LABELS and header["parts"] == PARTS
        assert all(z[name].dtype.kind == "i" for name in z.files if name != "header")


def test_wrong_version_is_refused(saved, tmp_path):
    """A file of another format version is refused and says which version it is."""
    _, path = saved
    bad = tmp_path / "v2.rhgn"
    _rewrite(path, bad, "header", _with_header(lambda h: h.update(version=2)))
    _refused(bad, "format version 2 is not supported")


def test_truncated_file_is_refused(saved, tmp_path):
    """Any prefix of the file is refused."""
    _, path = saved
    data = path.read_bytes()
    for cut in (0, 3, 100, len(data) // 2, len(data) - 1):
        bad = tmp_path / f"cut{cut}.rhgn"
        bad.write_bytes(data[:cut])
        _refused(bad, "damaged or truncated|not an R-HGN model file")


def test_altered_counts_are_refused(saved, tmp_path):
    """Changing one label count (with a valid zip) breaks the checksum."""
    _, path = saved
    bad = tmp_path / "counts.rhgn"

    def bump(a: np.ndarray) -> np.ndarray:
        a = a.copy()
        a[0, 0] += 1
        return a
    _rewrite(path, bad, "part1_counts", bump)
    _refused(bad, "checksum mismatch")


def test_altered_labels_are_refused(saved, tmp_path):
    """Changing the header's labels breaks the checksum."""
    _, path = saved
    bad = tmp_path / "labels.rhgn"
    _rewrite(path, bad, "header", _with_header(lambda h: h.update(labels=["x", "y", "z"])))
    _refused(bad, "checksum mismatch")


def test_reshaped_array_is_refused(saved, tmp_path):
    """An array whose shape disagrees with the header is refused."""
    _, path = saved
    bad = tmp_path / "shape.rhgn"
    _rewrite(path, bad, "upper_counts", lambda a: a[:-1])
    _refused(bad, "does not match the header")


def test_missing_and_foreign_files_are_refused(tmp_path):
    """A missing file, a text file and an npz of something else are refused."""
    _refused(tmp_path / "absent.rhgn", "cannot read")
    text = tmp_path / "text.rhgn"
    text.write_text("labels: [1.1]\n")
    _refused(text, "not an npz archive")
    other = tmp_path / "other.npz"
    with open(other, "wb") as f:
        np.savez(f, a=np.arange(3))
    _refused(other, "no header")


@given(st.data())
@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_any_changed_byte_is_refused_or_harmless(saved, tmp_path, data):
    """With one byte of the file changed, load refuses it or predicts exactly as before."""
    model, path = saved
    raw = bytearray(path.read_bytes())
    i = data.draw(st.integers(0, len(raw) - 1))
    raw[i] ^= data.draw(st.integers(1, 255))
    bad = tmp_path / "flip.rhgn"
    bad.write_bytes(bytes(raw))
    try:
        loaded = RHGN.load(bad)
    except ModelFileError as err:
        assert "\n" not in str(err)
        return
    a, fa = model.predict_proba_many(_queries())
    b, fb = loaded.predict_proba_many(_queries())
    assert np.array_equal(a, b, equal_nan=True) and np.array_equal(fa, fb)


def test_saving_an_untrained_model_is_refused(tmp_path):
    """There is nothing to save before fit."""
    with pytest.raises(ValueError, match="not trained"):
        RHGN(LABELS, parts=PARTS).save(tmp_path / "m.rhgn")
    assert not (tmp_path / "m.rhgn").exists()


def test_save_writes_the_named_path(tmp_path):
    """save writes exactly the given path (no suffix added), replacing an older file."""
    path = tmp_path / "model.bin"
    path.write_text("old")
    _train().save(path)
    assert RHGN.load(path).labels == tuple(LABELS)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.bin"]


def _crafted(tmp_path: Path, change) -> Path:
    """A file with a valid checksum whose contents were changed before writing."""
    from rhgn.modelfile import read_model, write_model
    model, path = _train(), tmp_path / "src.rhgn"
    model.save(path)
    fields, arrays = read_model(path)
    change(fields, arrays)
    out = tmp_path / "crafted.rhgn"
    write_model(out, fields, arrays)
    return out


@pytest.mark.parametrize("change, match", [
    (lambda f, a: a.update(part0_patterns=np.vstack([a["part0_patterns"][:1]] * 2),
                           part0_counts=a["part0_counts"][:2]), "repeated patterns"),
    (lambda f, a: a["part1_counts"].__setitem__((0, 0), -1), "counts >= 0"),
    (lambda f, a: a["upper_patterns"].__setitem__((0, 0), 7), "label indices"),
    (lambda f, a: a.pop("upper_counts"), "arrays missing"),
    (lambda f, a: f.update(parts=[[0, 1, 2], [3, 4]]), r"unexpected \['part2_counts'"),
    (lambda f, a: f.update(mode="fuzzy"), "header: mode"),
    (lambda f, a: f.update(labels="1.1"), "header: labels"),
])
def test_inconsistent_contents_are_refused(tmp_path, change, match):
    """Contents that pass the checksum but contradict the model's rules are refused."""
    _refused(_crafted(tmp_path, change), match)
