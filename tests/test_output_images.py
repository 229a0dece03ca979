"""sRGB encoding and image files: reference values, exact rounding, round trips, refusals and fault injection."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

import stimuli.output as output
from stimuli.errors import FacsimError, OutputError
from stimuli.output import (
    check_output_path,
    encode,
    jsonable,
    linear_to_srgb,
    read_image,
    sidecar_path,
    srgb_to_linear,
    write_image,
)
from stimuli.output import images as images_module

with warnings.catch_warnings():
    # colour-science warns at import that matplotlib is absent; the plotting API is not used here
    warnings.simplefilter("ignore")
    import colour


def _colour_encode(x) -> np.ndarray:
    """colour-science's sRGB encoding (float64), the reference."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(colour.cctf_encoding(np.asarray(x, np.float64), function="sRGB"), np.float64)


def _colour_decode(x) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(colour.cctf_decoding(np.asarray(x, np.float64), function="sRGB"), np.float64)


def _frame(h: int = 17, w: int = 23, seed: int = 0) -> np.ndarray:
    """A linear RGBA frame with every interesting alpha (0, partial, 1) and colour under zero alpha."""
    rng = np.random.default_rng(seed)
    frame = rng.random((h, w, 4), dtype=np.float32)
    frame[0, :, 3] = 0.0  # transparent, colour still set: straight alpha must keep it
    frame[1, :, 3] = 1.0
    frame[2, :, 3] = 0.5
    frame[3, :4, :3] = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0031308, 0.5, 0.18], [0.04, 0.9, 0.999]]
    return frame


def _listing(folder: Path) -> list[str]:
    return sorted(os.listdir(folder))


# ---------------------------------------------------------------------------------------------- sRGB curve


def test_linear_to_srgb_matches_colour_science():
    x = np.concatenate([np.linspace(0, 1, 10001), np.random.default_rng(1).random(10000)]).astype(np.float32)
    got = linear_to_srgb(x)
    assert got.dtype == np.float32 and got.shape == x.shape
    np.testing.assert_allclose(got, _colour_encode(x), rtol=2e-7, atol=1e-8)


def test_srgb_to_linear_matches_colour_science_and_inverts():
    v = np.linspace(0, 1, 10001).astype(np.float32)
    got = srgb_to_linear(v)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, _colour_decode(v), rtol=2e-7, atol=1e-9)
    np.testing.assert_allclose(linear_to_srgb(got), v, atol=2e-7)


def test_curve_reference_values():
    # IEC 61966-2-1: both ends fixed; the linear segment is 12.92 L; mid-grey 0.18 -> 0.46135613
    assert float(linear_to_srgb(0.0)) == 0.0
    assert float(linear_to_srgb(1.0)) == pytest.approx(1.0, abs=1e-7)
    assert float(linear_to_srgb(0.002)) == pytest.approx(12.92 * 0.002, rel=1e-6)
    assert float(linear_to_srgb(0.18)) == pytest.approx(0.46135613, abs=1e-7)
    assert float(srgb_to_linear(0.04)) == pytest.approx(0.04 / 12.92, rel=1e-6)
    assert float(srgb_to_linear(0.5)) == pytest.approx(0.21404114, abs=1e-7)


def test_curve_clips_domain_and_keeps_shape():
    x = np.array([[-0.5, -np.inf], [2.0, np.inf]], np.float32)
    np.testing.assert_array_equal(linear_to_srgb(x), [[0.0, 0.0], [1.0, 1.0]])
    np.testing.assert_array_equal(srgb_to_linear(x), [[0.0, 0.0], [1.0, 1.0]])
    cube = np.full((2, 3, 4, 5), 0.25, np.float32)
    assert linear_to_srgb(cube).shape == cube.shape


@pytest.mark.parametrize("function", [linear_to_srgb, srgb_to_linear, lambda x: encode(x, "uint8")])
def test_nan_is_refused(function):
    x = np.zeros((2, 2, 4), np.float32)
    x[1, 1, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        function(x)


# --------------------------------------------------------------------------------------------------- encode


@pytest.mark.parametrize(
    "dtype, expected, alpha_expected",
    [
        # 0.0031308 -> 0.0404499 * 255 = 10.31; 0.5 -> 0.7353570 * 255 = 187.52; alpha stays linear
        ("uint8", [0, 10, 188, 255], [0, 1, 128, 255]),
        ("uint16", [0, 2651, 48192, 65535], [0, 205, 32768, 65535]),
    ],
)
def test_encode_exact_values(dtype, expected, alpha_expected):
    x = np.array([0.0, 0.0031308, 0.5, 1.0], np.float32)
    rgba = np.stack([x, x, x, x], axis=-1)  # rows: the four values, in every channel
    codes = encode(rgba, dtype)
    assert codes.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(codes[:, 0], expected)
    np.testing.assert_array_equal(codes[:, 2], expected)
    np.testing.assert_array_equal(codes[:, 3], alpha_expected)
    scale = np.iinfo(dtype).max
    np.testing.assert_array_equal(expected, np.rint(_colour_encode(x) * scale))


@pytest.mark.parametrize("dtype", ["uint8", "uint16"])
def test_encode_is_correctly_rounded_everywhere(dtype):
    scale = np.iinfo(dtype).max
    rng = np.random.default_rng(7)
    # the hard cases: the float32 neighbours of every rounding threshold, found from colour-science's inverse
    t = _colour_decode((np.arange(scale) + 0.5) / scale).astype(np.float32)
    near = [t]
    for direction in (0.0, 2.0):
        step = t
        for _ in range(2):
            step = np.nextafter(step, np.float32(direction))
            near.append(step)
    x = np.concatenate([rng.random(300_000, dtype=np.float32), np.linspace(0, 1, 100_001, dtype=np.float32), *near])
    codes = encode(np.stack([x, x, x], axis=-1), dtype)[:, 0].astype(np.int64)
    reference = np.rint(_colour_encode(x) * scale).astype(np.int64)
    assert np.count_nonzero(codes != reference) == 0


def test_every_8bit_code_decodes_and_encodes_back():
    k = np.arange(256)
    linear = srgb_to_linear(k / 255.0)
    np.testing.assert_array_equal(encode(np.stack([linear] * 3, -1), "uint8")[:, 0], k)


def test_encode_out_of_range_and_infinities():
    x = np.array([[-1.0, -np.inf, 2.0, np.inf], [np.finfo(np.float32).max, -0.0, 1e-30, 0.5]], np.float32)
    np.testing.assert_array_equal(encode(x, "uint8"), [[0, 0, 255, 255], [255, 0, 0, 128]])
    np.testing.assert_array_equal(encode(x, "uint16"), [[0, 0, 65535, 65535], [65535, 0, 0, 32768]])


def test_encode_float_is_linear_and_unchanged_half_is_clipped():
    x = _frame() * np.float32(3.0)  # values above 1 are legitimate in linear float output
    out = encode(x, "float")
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, x)
    big = np.array([[1e6, -1e6, 0.25, 1.0]], np.float32)
    half = encode(big, "half")
    assert half.dtype == np.float16
    np.testing.assert_array_equal(half, np.array([[65504, -65504, 0.25, 1.0]], np.float16))


def test_encode_refuses_unknown_dtype_and_bad_shape():
    with pytest.raises(ValueError, match="valid values: uint8, uint16, float, half"):
        encode(np.zeros((1, 4), np.float32), "uint12")
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\) RGB or \(\.\.\., 4\) RGBA"):
        encode(np.zeros((4, 5), np.float32), "uint8")


# ----------------------------------------------------------------------------------------------- round trips

_META = {"au": [1, 2, 12], "intensity": "C", "weights": {"AU12": 0.75}, "protocol_sha256": "ab" * 32,
         "software": "facsim 0.1.0", "note": "smile \u00e9"}


@pytest.mark.parametrize(
    "name, dtype",
    [("f.png", "uint8"), ("f.png", "uint16"), ("f.tif", "uint8"), ("f.tif", "uint16"), ("f.tiff", "float"),
     ("f.exr", "float"), ("f.exr", "half")],
)
def test_round_trip_pixels_and_metadata(tmp_path, name, dtype):
    frame = _frame()
    path = write_image(tmp_path / name, frame, dtype=dtype, metadata=_META)
    assert path == tmp_path / name and path.is_file()
    pixels, meta = read_image(path)
    expected = encode(frame, dtype)
    assert pixels.dtype == expected.dtype and pixels.shape == (17, 23, 4)
    np.testing.assert_array_equal(pixels, expected)
    assert meta == _META
    inp = oiio.ImageInput.open(str(path))
    try:
        assert inp.spec().get_string_attribute("Software") == "facsim 0.1.0"
        assert json.loads(inp.spec().get_string_attribute("ImageDescription")) == _META
    finally:
        inp.close()
    assert _listing(tmp_path) == [name]  # no temporary or probe file left


def test_png_keeps_straight_alpha_and_top_row_first(tmp_path):
    frame = np.zeros((2, 2, 4), np.float32)
    frame[0, 0] = [1.0, 0.0, 0.0, 0.0]  # red, fully transparent, top left
    frame[1, 1] = [0.0, 0.0, 0.5, 0.5]
    pixels, _ = read_image(write_image(tmp_path / "a.png", frame))
    np.testing.assert_array_equal(pixels[0, 0], [255, 0, 0, 0])
    np.testing.assert_array_equal(pixels[1, 1], [0, 0, 188, 128])
    # a reader that premultiplies (OpenImageIO's default) sees the same file as associated alpha
    inp = oiio.ImageInput.open(str(tmp_path / "a.png"))
    try:
        assert inp.read_image(format="unknown")[0, 0, 0] == 0
    finally:
        inp.close()


@pytest.mark.parametrize("name, dtype", [("a.png", "uint8"), ("a.tif", "uint16"), ("a.exr", "float")])
def test_alpha_false_writes_rgb(tmp_path, name, dtype):
    frame = _frame()
    pixels, _ = read_image(write_image(tmp_path / name, frame, dtype=dtype, alpha=False))
    assert pixels.shape == (17, 23, 3)
    np.testing.assert_array_equal(pixels, encode(frame, dtype)[..., :3])


def test_metadata_numpy_types_become_json(tmp_path):
    meta = {"weights": np.array([0.25, 0.5], np.float32), "n": np.int64(3), "ok": np.bool_(True),
            "grid": np.arange(4).reshape(2, 2), "scale": np.float64(1.5), "where": Path("out/a.png"),
            "pair": (1, 2), "nested": {np.str_("k"): [np.uint8(7)]}}
    _, got = read_image(write_image(tmp_path / "m.png", _frame(), metadata=meta))
    assert got == {"weights": [0.25, 0.5], "n": 3, "ok": True, "grid": [[0, 1], [2, 3]], "scale": 1.5,
                   "where": "out/a.png", "pair": [1, 2], "nested": {"k": [7]}}
    assert type(got["n"]) is int and type(got["ok"]) is bool


def test_metadata_without_json_form_is_refused_before_writing(tmp_path):
    with pytest.raises(ValueError, match=r"metadata\['weights'\]\[1\] is nan"):
        write_image(tmp_path / "m.png", _frame(), metadata={"weights": [0.1, float("nan")]})
    with pytest.raises(ValueError, match="object"):
        jsonable({"x": object()})
    assert _listing(tmp_path) == []


def test_no_metadata_reads_back_empty_and_software_defaults(tmp_path):
    path = write_image(tmp_path / "plain.png", _frame())
    assert read_image(path)[1] == {}
    inp = oiio.ImageInput.open(str(path))
    try:
        assert inp.spec().get_string_attribute("Software") == "facsim"
    finally:
        inp.close()


def test_foreign_description_is_not_metadata(tmp_path):
    path = tmp_path / "foreign.png"
    out = oiio.ImageOutput.create(str(path))
    spec = oiio.ImageSpec(2, 2, 3, oiio.UINT8)
    spec.attribute("ImageDescription", "holiday snap")
    assert out.open(str(path), spec) and out.write_image(np.zeros((2, 2, 3), np.uint8))
    out.close()
    pixels, meta = read_image(path)
    assert meta == {} and pixels.shape == (2, 2, 3)


@pytest.mark.parametrize("name, dtype", [("a.png", "uint8"), ("a.tif", "uint16"), ("a.exr", "half")])
def test_same_input_gives_same_bytes(tmp_path, name, dtype):
    # no time stamp is written, so a stimulus file's hash names its content
    (tmp_path / "first").mkdir()
    first = write_image(tmp_path / "first" / name, _frame(), dtype=dtype, metadata=_META).read_bytes()
    second = write_image(tmp_path / name, _frame(), dtype=dtype, metadata=_META).read_bytes()
    assert first == second
    inp = oiio.ImageInput.open(str(tmp_path / name))
    try:
        assert inp.spec().getattribute("DateTime") is None
    finally:
        inp.close()


def test_premultiplied_input_is_divided_out_for_png_and_kept_for_exr(tmp_path):
    frame = np.zeros((1, 3, 4), np.float32)
    frame[0, 0] = [0.25, 0.25, 0.25, 0.5]  # premultiplied: straight colour 0.5
    frame[0, 1] = [0.0, 0.0, 0.0, 0.0]
    frame[0, 2] = [0.5, 0.0, 1.0, 1.0]
    png, _ = read_image(write_image(tmp_path / "p.png", frame, premultiplied=True))
    np.testing.assert_array_equal(png[0], [[188, 188, 188, 128], [0, 0, 0, 0], [188, 0, 255, 255]])
    exr, _ = read_image(write_image(tmp_path / "p.exr", frame, dtype="float", premultiplied=True))
    np.testing.assert_array_equal(exr, frame)


def test_sidecar_is_pretty_sorted_json(tmp_path):
    path = write_image(tmp_path / "face.png", _frame(), metadata=_META, sidecar=True)
    side = sidecar_path(path)
    assert side == tmp_path / "face.png.json"
    text = side.read_text(encoding="ascii")
    assert json.loads(text) == _META
    assert text == json.dumps(_META, sort_keys=True, indent=2) + "\n"
    assert _listing(tmp_path) == ["face.png", "face.png.json"]
    write_image(tmp_path / "other.png", _frame())
    assert not sidecar_path(tmp_path / "other.png").exists()


def test_compression_levels(tmp_path):
    yy, xx = np.mgrid[0:64, 0:64].astype(np.float32) / 63
    smooth = np.stack([xx, yy, xx * yy, np.ones_like(xx)], -1)
    sizes = {}
    for name, level in (("p0.png", 0), ("p9.png", 9), ("t0.tif", None), ("t6.tif", 6), ("e0.exr", 0), ("e6.exr", 6)):
        dtype = "float" if name.endswith(".exr") else "uint8"
        path = write_image(tmp_path / name, smooth, dtype=dtype, compression=level)
        np.testing.assert_array_equal(read_image(path)[0], encode(smooth, dtype))
        sizes[name] = path.stat().st_size
    assert sizes["p9.png"] < sizes["p0.png"]
    assert sizes["t6.tif"] < sizes["t0.tif"]
    assert sizes["e6.exr"] < sizes["e0.exr"]
    for bad in (10, -1, 2.5, True):
        with pytest.raises(ValueError, match="compression"):
            write_image(tmp_path / "bad.png", smooth, compression=bad)
    assert not (tmp_path / "bad.png").exists()


# ------------------------------------------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    "name, dtype, match",
    [
        ("a.jpg", "uint8", r"unsupported extension '\.jpg'; valid extensions: \.png, \.tif, \.tiff, \.exr"),
        ("noext", "uint8", "unsupported extension '\\(none\\)'"),
        ("a.png", "float", r"\.png files cannot hold 'float' samples; valid dtypes for \.png: uint8, uint16"),
        ("a.exr", "uint8", r"\.exr files cannot hold 'uint8' samples"),
        ("a.tif", "half", r"\.tif files cannot hold 'half' samples"),
        ("a.png", "int7", "unknown dtype 'int7'; valid values: uint8, uint16, float, half"),
    ],
)
def test_refused_before_any_file_is_created(tmp_path, name, dtype, match):
    with pytest.raises(OutputError, match=match) as info:
        check_output_path(tmp_path / name, dtype)
    assert str(tmp_path / name) in str(info.value)
    with pytest.raises(OutputError, match=match):
        write_image(tmp_path / name, _frame(), dtype=dtype)
    assert _listing(tmp_path) == []


def test_unwritable_parent_is_refused(tmp_path):
    blocker = tmp_path / "somefile.txt"
    blocker.write_text("not a directory")
    with pytest.raises(OutputError, match="is a file, not a directory") as info:
        write_image(blocker / "x.png", _frame())
    assert "x.png" in str(info.value)
    with pytest.raises(OutputError, match="does not exist"):
        check_output_path(tmp_path / "missing" / "deeper" / "x.png")
    (tmp_path / "isdir.png").mkdir()
    with pytest.raises(OutputError, match="is a directory"):
        write_image(tmp_path / "isdir.png", _frame())
    (tmp_path / "s.png.json").mkdir()
    with pytest.raises(OutputError, match="sidecar"):
        write_image(tmp_path / "s.png", _frame(), sidecar=True)
    assert _listing(tmp_path) == ["isdir.png", "s.png.json", "somefile.txt"]
    assert isinstance(info.value, FacsimError) and isinstance(info.value, OSError)


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(OutputError, match="not writable"):
            check_output_path(folder / "x.png")
    finally:
        folder.chmod(0o755)


def test_directory_that_refuses_files_is_refused(tmp_path, monkeypatch):
    # what a read-only mount or a root-squashed share does (chmod cannot show it to root): creating fails
    real_open = os.open

    def refusing(path, flags, *args):
        if Path(path).parent == tmp_path:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *args)

    monkeypatch.setattr(images_module.os, "open", refusing)
    with pytest.raises(OutputError, match=r"is not writable \(Permission denied\)"):
        check_output_path(tmp_path / "x.png")
    monkeypatch.undo()
    assert _listing(tmp_path) == []


def test_bad_pixels_are_refused_before_writing(tmp_path):
    with pytest.raises(ValueError, match=r"\(H, W, 4\)"):
        write_image(tmp_path / "a.png", np.zeros((4, 4, 3), np.float32))
    with pytest.raises(TypeError, match="linear-light floats"):
        write_image(tmp_path / "a.png", np.zeros((4, 4, 4), np.uint8))
    frame = _frame()
    frame[5, 5, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        write_image(tmp_path / "a.png", frame)
    assert _listing(tmp_path) == []


# -------------------------------------------------------------------------------------------- fault injection


def _good_file(tmp_path: Path, name: str) -> bytes:
    path = write_image(tmp_path / name, _frame(seed=3), metadata={"good": True}, sidecar=True)
    return path.read_bytes()


@pytest.mark.parametrize("error", [RuntimeError("disk on fire"), MemoryError()])
def test_exception_during_write_leaves_old_file_and_no_partial(tmp_path, monkeypatch, error):
    before = _good_file(tmp_path, "face.png")
    sidecar_before = sidecar_path(tmp_path / "face.png").read_bytes()

    def exploding(self, *args, **kwargs):
        raise error

    monkeypatch.setattr(oiio.ImageOutput, "write_image", exploding)
    with pytest.raises(type(error)):
        write_image(tmp_path / "face.png", _frame(seed=4), metadata={"good": False}, sidecar=True)
    monkeypatch.undo()
    assert (tmp_path / "face.png").read_bytes() == before
    assert sidecar_path(tmp_path / "face.png").read_bytes() == sidecar_before
    assert _listing(tmp_path) == ["face.png", "face.png.json"]


def test_failed_write_reported_by_oiio_is_output_error(tmp_path, monkeypatch):
    before = _good_file(tmp_path, "face.tif")
    monkeypatch.setattr(oiio.ImageOutput, "write_image", lambda self, *a, **k: False)
    with pytest.raises(OutputError, match="writing .* failed"):
        write_image(tmp_path / "face.tif", _frame(seed=4))
    monkeypatch.undo()
    assert (tmp_path / "face.tif").read_bytes() == before
    assert _listing(tmp_path) == ["face.tif", "face.tif.json"]
    np.testing.assert_array_equal(read_image(tmp_path / "face.tif")[0], encode(_frame(seed=3), "uint8"))


def test_failed_move_into_place_leaves_no_temporary(tmp_path, monkeypatch):
    before = _good_file(tmp_path, "face.png")

    def refusing(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(images_module.os, "replace", refusing)
    with pytest.raises(OutputError, match="No space left on device"):
        write_image(tmp_path / "face.png", _frame(seed=4), sidecar=True)
    monkeypatch.undo()
    assert (tmp_path / "face.png").read_bytes() == before
    assert _listing(tmp_path) == ["face.png", "face.png.json"]


def test_sidecar_failure_leaves_no_half_sidecar(tmp_path, monkeypatch):
    calls = []
    real_replace = os.replace

    def second_fails(src, dst):
        calls.append(dst)
        if len(calls) == 2:  # the image went into place; the sidecar move fails
            raise OSError(5, "Input/output error")
        return real_replace(src, dst)

    monkeypatch.setattr(images_module.os, "replace", second_fails)
    with pytest.raises(OutputError, match="face.png.json"):
        write_image(tmp_path / "face.png", _frame(), metadata={"a": 1}, sidecar=True)
    monkeypatch.undo()
    assert _listing(tmp_path) == ["face.png"]  # no temporary, no partial sidecar
    assert read_image(tmp_path / "face.png")[1] == {"a": 1}  # the embedded copy is whole


# ------------------------------------------------------------------------------------------- public surface


def test_every_public_name_resolves_and_the_metadata_goes_in_the_image_description():
    for name in output.__all__:
        assert hasattr(output, name), name
    assert output.METADATA_ATTRIBUTE == "ImageDescription"
