"""The served stimulus set: metadata-free copies that decode to the same pixels, opaque URLs, no path beyond the
cache, a missing or changed image refused, PNG only, the mask. The set is rendered once with the real renderer."""

from __future__ import annotations

import hashlib
import re
import shutil
import struct

import numpy as np
import pytest

from stimuli.output.images import read_image
from stimuli.protocol import expand, load_protocol
from stimuli.sets import manifest as mf
from stimuli.sets.render_set import render_set
from study.catalogue import KEPT_CHUNKS, MASK_GRID, Catalogue, CatalogueError, scramble, strip_png

# neutral is not the first image, so the mask's choice of the first neutral face is visible
PROTOCOL = """
facsim_protocol = 1
[study]
name = "catalogue-test"
[stimuli]
size = 32
format = "{format}"
dtype = "{dtype}"
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["anger", "neutral", "happiness"]
[[stimuli.blocks]]
name = "map"
design = "domain-map"
points = [[0.5, 0.5]]
"""


def render(folder, fmt="png", dtype="uint8", text=PROTOCOL):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "p.toml"
    path.write_text(text.format(format=fmt, dtype=dtype))
    proto = load_protocol(path)
    render_set(expand(proto), folder / "set", protocol_hash=proto.hash, jobs=1, progress=False)
    return proto, folder / "set"


@pytest.fixture(scope="session")
def rendered(tmp_path_factory):
    return render(tmp_path_factory.mktemp("catalogue"))


@pytest.fixture(scope="session")
def catalogue(rendered, tmp_path_factory):
    return Catalogue.build(rendered[1], tmp_path_factory.mktemp("cache"))


def chunk_types(data: bytes) -> list[bytes]:
    out, i = [], 8
    while i < len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        out.append(data[i + 4:i + 8])
        i += 12 + n
    return out


def test_the_catalogue_lists_the_set(rendered, catalogue):
    proto, folder = rendered
    manifest = mf.read_manifest(folder)
    assert len(catalogue) == len(manifest) == 4
    assert catalogue.ids == tuple(manifest["id"])
    assert catalogue.protocol_hash == proto.hash
    assert catalogue.manifest["id"].tolist() == manifest["id"].tolist()


def test_a_served_copy_has_the_same_pixels_and_no_metadata(rendered, catalogue):
    folder = rendered[1]
    for row in catalogue.manifest.to_dict("records"):
        original = folder / row["file"]
        served = catalogue.path(catalogue.digest(row["id"]))
        assert served is not None and served.parent == catalogue.cache_dir
        before, meta_before = read_image(original)
        after, meta_after = read_image(served)
        assert meta_before and meta_after == {}  # the original carries its render record, the copy nothing
        assert after.dtype == before.dtype and np.array_equal(after, before)
        data = served.read_bytes()
        kinds = chunk_types(data)
        assert set(kinds) <= KEPT_CHUNKS and {b"IHDR", b"IDAT", b"IEND"} <= set(kinds)
        assert not {b"tEXt", b"zTXt", b"iTXt", b"tIME", b"eXIf"} & set(kinds)
        assert b"tEXt" in chunk_types(original.read_bytes())
        assert row["id"].encode() not in data and b"facsim" not in data and b"anger" not in data
        assert served.name == hashlib.sha256(data).hexdigest() + ".png"


def test_a_url_reveals_nothing_but_a_content_hash(catalogue):
    urls = [catalogue.url(i) for i in catalogue.ids]
    assert len(set(urls)) == len(urls)
    levels = {str(v).lower() for c in catalogue.manifest.columns if c.startswith("factor.")
              for v in catalogue.manifest[c] if isinstance(v, str) and len(v) > 2}
    for sid, url in zip(catalogue.ids, urls):
        m = re.fullmatch(r"/stimuli/([0-9a-f]{64})\.png", url)
        assert m, url
        assert sid not in url and not any(level in url for level in levels)
        assert m.group(1) not in set(catalogue.manifest["sha256"])  # not even the original file's hash
        assert catalogue.path(m.group(1)).read_bytes() and url == f"/stimuli/{catalogue.digest(sid)}.png"
    with pytest.raises(CatalogueError, match="no stimulus 'nope'"):
        catalogue.url("nope")


def test_only_the_catalogue_digests_have_a_path(catalogue, tmp_path):
    digest = catalogue.digest(catalogue.ids[0])
    assert catalogue.path(digest) == catalogue.cache_dir / f"{digest}.png"
    assert catalogue.path(catalogue.mask_url[len("/stimuli/"):-len(".png")]).is_file()
    (catalogue.cache_dir / ("0" * 64 + ".png")).write_bytes(b"not ours")
    for bad in ("0" * 64, digest.upper(), digest + ".png", digest[:-1], "../" + digest, f"{digest}/../x",
                "/etc/passwd", "", None, 12, digest[:32] + "/" + digest[33:]):
        assert catalogue.path(bad) is None, bad


def test_a_rebuild_reuses_the_cache_and_repairs_a_damaged_copy(rendered, catalogue):
    digest = catalogue.digest(catalogue.ids[1])
    damaged = catalogue.cache_dir / f"{digest}.png"
    stamps = {p.name: p.stat().st_mtime_ns for p in catalogue.cache_dir.glob("*.png") if p != damaged}
    damaged.write_bytes(b"damaged")
    again = Catalogue.build(rendered[1], catalogue.cache_dir)
    assert [again.url(i) for i in again.ids] == [catalogue.url(i) for i in catalogue.ids]
    assert again.mask_url == catalogue.mask_url
    assert hashlib.sha256(damaged.read_bytes()).hexdigest() == digest
    assert all(p.stat().st_mtime_ns == stamps[p.name] for p in catalogue.cache_dir.glob("*.png") if p.name in stamps)
    assert not [p for p in catalogue.cache_dir.iterdir() if p.name.startswith(".")]  # no temporary left


def test_a_missing_or_changed_image_is_refused_by_name(rendered, tmp_path):
    folder = tmp_path / "set"
    shutil.copytree(rendered[1], folder)
    manifest = mf.read_manifest(folder)
    changed = folder / manifest["file"][2]
    changed.write_bytes(changed.read_bytes() + b"\0")
    with pytest.raises(CatalogueError, match=re.escape(str(changed)) + ".*has changed"):
        Catalogue.build(folder, tmp_path / "cache")
    changed.unlink()
    with pytest.raises(CatalogueError, match=re.escape(str(changed)) + ".*missing"):
        Catalogue.build(folder, tmp_path / "cache")
    with pytest.raises(CatalogueError, match="no manifest"):
        Catalogue.build(tmp_path / "nowhere", tmp_path / "cache")


def test_a_set_of_several_protocols_is_refused(rendered, tmp_path):
    folder = tmp_path / "set"
    shutil.copytree(rendered[1], folder)
    frame = mf.read_manifest(folder)
    frame.loc[0, "protocol_hash"] = "0" * 64
    mf.write_manifest(frame, folder)
    with pytest.raises(CatalogueError, match="several protocols"):
        Catalogue.build(folder, tmp_path / "cache")


def test_only_png_sets_can_be_shown(tmp_path):
    text = PROTOCOL.replace('expressions = ["anger", "neutral", "happiness"]', 'expressions = ["anger"]')
    text = text.split("[[stimuli.blocks]]\nname = \"map\"")[0].replace("size = 32", "size = 16")
    _, folder = render(tmp_path, fmt="tif", text=text)
    with pytest.raises(CatalogueError, match='tif images, which browsers cannot show: render it with format = "png"'):
        Catalogue.build(folder, tmp_path / "cache")
    assert not (tmp_path / "cache").exists() or not list((tmp_path / "cache").iterdir())


def test_a_sixteen_bit_set_is_served_exactly(tmp_path):
    text = PROTOCOL.split("[[stimuli.blocks]]\nname = \"map\"")[0]
    _, folder = render(tmp_path, dtype="uint16", text=text)
    catalogue = Catalogue.build(folder, tmp_path / "cache")
    for row in catalogue.manifest.to_dict("records"):
        before, _ = read_image(folder / row["file"])
        after, meta = read_image(catalogue.path(catalogue.digest(row["id"])))
        assert before.dtype == np.uint16 and np.array_equal(before, after) and meta == {}
    mask, _ = read_image(catalogue.path(catalogue.mask_url[9:-4]))
    assert mask.dtype == np.uint16


def blocks_of(pixels, grid=MASK_GRID):
    h, w, c = pixels.shape
    bh, bw = h // grid, w // grid
    return sorted(pixels[y:y + bh, x:x + bw].tobytes() for y in range(0, h, bh) for x in range(0, w, bw))


def test_the_mask_shuffles_the_blocks_of_the_first_neutral_face(rendered, catalogue, tmp_path):
    folder = rendered[1]
    manifest = catalogue.manifest
    neutral = manifest.loc[manifest["factor.expression"] == "neutral", "file"].iloc[0]
    assert manifest["file"].iloc[0] != neutral
    face, _ = read_image(folder / neutral)
    path = catalogue.path(catalogue.mask_url[len("/stimuli/"):-len(".png")])
    mask, meta = read_image(path)
    assert meta == {} and mask.shape == face.shape and mask.dtype == face.dtype
    assert not np.array_equal(mask, face)
    assert blocks_of(mask) == blocks_of(face)  # the same blocks, moved
    assert not {b"tEXt", b"zTXt", b"iTXt", b"eXIf"} & set(chunk_types(path.read_bytes()))
    # seeded: the same mask from a fresh build, another from another seed
    assert Catalogue.build(folder, tmp_path / "a").mask_url == catalogue.mask_url
    assert Catalogue.build(folder, tmp_path / "b", mask_seed=1).mask_url != catalogue.mask_url


def test_scramble_and_strip_on_their_own():
    pixels = np.arange(6 * 5 * 3, dtype=np.uint8).reshape(6, 5, 3)
    out = scramble(pixels, seed=3, grid=2)  # blocks of 3 x 2; the last column stays
    assert np.array_equal(out[:, 4], pixels[:, 4])
    assert sorted(out[:, :4].reshape(-1, 3).tolist()) == sorted(pixels[:, :4].reshape(-1, 3).tolist())
    assert np.array_equal(scramble(pixels, seed=3, grid=2), out)
    with pytest.raises(CatalogueError, match="not a PNG"):
        strip_png(b"GIF89a", "x.gif")
    with pytest.raises(CatalogueError, match="truncated"):
        strip_png(b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR", "x.png")


def test_a_rebuild_of_an_unchanged_set_reads_no_image(rendered, tmp_path, monkeypatch):
    """The cache's index: a second build of the same set trusts it (no image read, the manifest read on first
    use) and serves the same URLs; a set changed in place is checked in full again."""
    from study import catalogue as cat

    folder = tmp_path / "set"
    shutil.copytree(rendered[1], folder)
    first = Catalogue.build(folder, tmp_path / "cache")
    assert not first.from_index and (tmp_path / "cache" / cat.INDEX_NAME).is_file()
    reads = []
    real = cat.Path.read_bytes
    monkeypatch.setattr(cat.Path, "read_bytes", lambda self: reads.append(self) or real(self))
    again = Catalogue.build(folder, tmp_path / "cache")
    assert again.from_index and reads == []
    assert [again.url(i) for i in again.ids] == [first.url(i) for i in first.ids] and again.mask_url == first.mask_url
    assert again.manifest["id"].tolist() == first.manifest["id"].tolist()
    monkeypatch.undo()
    image = folder / first.manifest["file"].iloc[0]
    image.write_bytes(image.read_bytes() + b"x")  # changed in place: no longer what the manifest says
    with pytest.raises(CatalogueError, match="has changed since it was rendered"):
        Catalogue.build(folder, tmp_path / "cache")
