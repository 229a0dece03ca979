"""Your own rig: an OBJ folder built here (a head-like ellipsoid with a nose and five ARKit-named targets) imports,
renders with its targets visibly moving pixels, and goes through ``facsim render --rig`` and ``facsim stimuli
--rig``; bad rigs are refused naming the file and the problem; other names go through a mapping template."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stimuli.errors import FACSError, RigError
from stimuli.facs.mapping import AUMapping
from stimuli.rig import FaceRig
from stimuli.rig.importing import import_rig, mapping_template, save_rig

FACSIM = [sys.executable, "-m", "facsim"]


@pytest.fixture(scope="module")
def imported(obj_head, tmp_path_factory):
    return import_rig(obj_head.write(tmp_path_factory.mktemp("objrig") / "head"))


# ------------------------------------------------------------------------------------------------ OBJ import


def test_obj_folder_imports_with_rescale_and_default_warnings(imported, obj_head):
    rig = imported.rig
    v, _, faces = obj_head.mesh()
    assert rig.n_vertices == len(v) and set(rig.target_names) == set(obj_head.targets(v))
    assert np.allclose(rig.neutral, v, atol=1e-6)  # metres -> decimetres
    text = "\n".join(imported.warnings)
    for expected in ("units look like metres: rescaled by 10", "arkit52.toml", "shaded as skin",
                     "landmarks estimated", "regions computed"):
        assert expected in text
    jaw = rig.deltas[rig.target_index("jawOpen")]
    assert np.abs(jaw - obj_head.targets(v)["jawOpen"]).max() <= 0.0005 + 1e-7  # thousandths of a decimetre
    lm = rig.landmarks
    assert lm["eye_l"][0] > 0.2 > -0.2 > lm["eye_r"][0] and abs(lm["eye_l"][1] - obj_head.EYE_Y) < 0.05
    assert abs(lm["mouth_center"][1] - obj_head.MOUTH_Y) < 0.08 and lm["head_top"][1] == pytest.approx(1.1)
    assert lm["chin"][1] < lm["mouth_center"][1] < lm["nose_tip"][1] < lm["eye_l"][1]
    prov = rig.provenance
    assert prov["importer_version"] and prov["source_units"] == "metres" and len(prov["source"]["files_sha256"]) == 6


def test_imported_rig_carries_the_arkit_mapping(imported, tmp_path):
    path = save_rig(imported, tmp_path / "head.npz")
    rig = FaceRig.load(path)
    assert rig.au_mapping_toml.startswith("# AU -> rig-target mapping for any rig with ARKit-52")
    mapping = AUMapping.for_rig(rig)
    assert set(mapping.supported_codes()) >= {12, 26, 43, 45}
    assert "lacks the target(s) browInnerUp" in mapping.describe(1)
    weights, _ = mapping.shape_weights(["26"], rig.target_names)
    assert weights[rig.target_index("jawOpen")] == pytest.approx(0.6)
    with pytest.raises(FACSError, match="lacks the target"):
        mapping.shape_weights(["1"], rig.target_names)
    assert rig.version != FaceRig.default().version


def test_obj_rig_renders_and_its_targets_move_pixels(imported, make_renderer):
    rig = imported.rig
    r = make_renderer(rig=rig, size=64)
    rest = r.render(np.zeros(rig.n_targets), dtype="uint8")
    face = rest[..., :3].astype(int)
    assert (np.abs(face - face[0, 0]).max(-1) > 10).mean() > 0.2  # the head fills the frame
    for name, at_least in (("jawOpen", 40), ("mouthSmileLeft", 5)):
        w = np.zeros(rig.n_targets)
        w[rig.target_index(name)] = 1.0
        moved = r.render(w, dtype="uint8")[..., :3].astype(int)
        assert (np.abs(moved - face).max(-1) > 8).sum() >= at_least, name


# ------------------------------------------------------------------------------------------------ bad rigs


def _rewrite(path: Path, edit) -> None:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(edit(lines)) + "\n")


def test_wrong_vertex_count_names_the_file_and_the_counts(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig")
    _rewrite(folder / "jawOpen.obj", lambda ls: [ls_ for i, ls_ in enumerate(ls) if i != 5])
    with pytest.raises(RigError) as err:
        import_rig(folder)
    n = len(obj_head.mesh()[0])
    assert f"jawOpen.obj: {n - 1} vertices, but neutral.obj has {n} (1 fewer)" in str(err.value)


def test_changed_faces_are_named(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig")
    _rewrite(folder / "eyeBlinkLeft.obj", lambda ls: ls[:-1])
    with pytest.raises(RigError, match=r"eyeBlinkLeft.obj: \d+ faces, but neutral.obj has \d+"):
        import_rig(folder)


def test_nan_names_the_file_and_vertex(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig")
    _rewrite(folder / "mouthSmileLeft.obj", lambda ls: [ls[0], "v nan 0 0", *ls[2:]])
    with pytest.raises(RigError, match=r"mouthSmileLeft.obj: 1 vertices hold NaN or infinite coordinates "
                                       r"\(first: vertex 1\)"):
        import_rig(folder)


def test_missing_neutral(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig")
    (folder / "neutral.obj").unlink()
    with pytest.raises(RigError, match=r"rig: no neutral.obj \(the neutral face\) in the folder \(found: "
                                       r"eyeBlinkLeft.obj"):
        import_rig(folder)


def test_unknown_target_names_need_a_mapping(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig", names={"jawOpen": "mouth_open", "mouthSmileLeft": "smile_L"})
    with pytest.raises(RigError) as err:
        import_rig(folder)
    text = str(err.value)
    assert "2 target name(s) are not ARKit-52 names" in text and "mouth_open, smile_L" in text
    assert "--write-mapping-template" in text and "--mapping MAP.toml" in text


@pytest.mark.parametrize("transform, message", [
    (lambda p: p[:, [0, 2, 1]] * [1, -1, 1], "the eyes lie toward +z of the mouth"),   # z-up
    (lambda p: p * [-1, 1, -1], "the face looks toward -z"),                           # turned around
    (lambda p: p * [1, -1, -1], "the eyes lie toward -y of the mouth"),                # upside down
    (lambda p: p * [-1, 1, 1], "move the -x side, but +x is the subject's left"),      # mirrored
])
def test_wrong_orientation_says_what_and_how_to_fix(tmp_path, transform, message, obj_head):
    folder = obj_head.write(tmp_path / "rig", transform=transform)
    with pytest.raises(RigError) as err:
        import_rig(folder)
    assert str(folder) in str(err.value) and message in str(err.value)
    assert "rotate" in str(err.value) or "turn" in str(err.value) or "mirrored" in str(err.value)


@pytest.mark.parametrize("scale, accepted", [(1.0, "decimetres"), (10.0, "centimetres"), (100.0, "millimetres"),
                                             (1000.0, None), (0.001, None)])
def test_scale_is_read_from_the_head_height(tmp_path, scale, accepted, obj_head):
    folder = obj_head.write(tmp_path / "rig", scale=scale)
    if accepted is None:
        with pytest.raises(RigError, match="fits no unit facsim accepts"):
            import_rig(folder)
        return
    rig = import_rig(folder).rig
    assert rig.provenance["source_units"] == accepted
    assert np.ptp(rig.neutral[:, 1]) == pytest.approx(2.2, abs=1e-5)


def test_off_centre_head_is_moved_onto_the_midline(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig", transform=lambda p: p + [0.4, 3.0, 0.0])
    imported = import_rig(folder)
    assert any("midline was at x = 0.400 dm" in w for w in imported.warnings)
    assert abs(imported.rig.neutral[:, 0].max() + imported.rig.neutral[:, 0].min()) < 1e-5


# ------------------------------------------------------------------------------------------------ mapping file


def test_mapping_template_then_import_with_the_mapping(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig", names={"jawOpen": "mouth_open"})
    text = mapping_template(folder)
    assert "'mouth_open': midline" in text and "'eyeBlinkLeft': left" in text
    assert "[au.26]" in text and "[au.12]" in text and 'unsupported = "not mapped yet"' in text
    assert "left = { \"mouthSmileLeft\" = 1 }" in text  # ARKit-named targets are filled in
    m = tmp_path / "map.toml"
    # fill in AU26 on the rig's own name
    m.write_text(text.replace('[au.26]\nname = "Jaw Drop"\n# both = { }\nunsupported = "not mapped yet"',
                              '[au.26]\nname = "Jaw Drop"\nboth = { mouth_open = 0.6 }\nsources = ["author"]'))
    imported = import_rig(folder, mapping=m)
    rig = imported.rig
    weights, _ = AUMapping.for_rig(rig).shape_weights(["26"], rig.target_names)
    assert weights[rig.target_index("mouth_open")] == pytest.approx(0.6)


def test_a_mapping_naming_missing_targets_is_refused(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig", names={"jawOpen": "mouth_open"})
    m = tmp_path / "map.toml"
    m.write_text('schema = 1\n[au.26]\nboth = { jaw_drop = 1.0 }\n')
    with pytest.raises(RigError, match=r"map.toml: the AU mapping does not fit the rig rig: .*AU26: jaw_drop"):
        import_rig(folder, mapping=m)


# ------------------------------------------------------------------------------------------------ command line


def run(*args, cwd=None):
    return subprocess.run([*FACSIM, *map(str, args)], capture_output=True, text=True, timeout=300, cwd=cwd)


@pytest.mark.slow
def test_cli_import_render_and_stimuli_with_an_imported_rig(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig")
    out = run("rig", "import", folder, "-o", tmp_path / "head.npz")
    assert out.returncode == 0, out.stderr
    assert "facsim: warning: the head is 0.22 units tall" in out.stderr and "version" in out.stdout
    img = run("render", "--rig", tmp_path / "head.npz", "--au", "26", "--au", "12", "--size", "48",
              "-o", tmp_path / "face.png")
    assert img.returncode == 0, img.stderr
    assert (tmp_path / "face.png").stat().st_size > 0
    listing = run("au", "list", "--rig", tmp_path / "head.npz")
    assert listing.returncode == 0 and "jawOpen 0.6" in listing.stdout
    protocol = tmp_path / "p.toml"
    protocol.write_text('facsim_protocol = 1\n[study]\nname = "own-rig"\n[stimuli]\nsize = 32\n'
                        '[[stimuli.blocks]]\ndesign = "list"\n[[stimuli.blocks.items]]\naus = ["26"]\n'
                        '[[stimuli.blocks.items]]\naus = ["L12"]\n')
    # two worker processes: each loads the rig from its file
    sets = run("stimuli", protocol, "--rig", tmp_path / "head.npz", "-o", tmp_path / "set", "-j", "2")
    assert sets.returncode == 0, sets.stderr
    assert "2 images" in sets.stdout
    # the default head cannot be told it has only these targets: the same protocol on it has other ids
    default = run("stimuli", protocol, "-o", tmp_path / "set_default")
    assert default.returncode == 0, default.stderr
    own = sorted(p.name for p in (tmp_path / "set" / "images").iterdir())
    assert own != sorted(p.name for p in (tmp_path / "set_default" / "images").iterdir())


def test_cli_protocol_needing_an_au_the_rig_lacks_is_refused(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig")
    assert run("rig", "import", folder, "-o", tmp_path / "head.npz").returncode == 0
    protocol = tmp_path / "p.toml"
    protocol.write_text('facsim_protocol = 1\n[study]\nname = "own-rig"\n[stimuli]\nsize = 32\n'
                        '[[stimuli.blocks]]\ndesign = "list"\n[[stimuli.blocks.items]]\naus = ["4"]\n')
    out = run("stimuli", protocol, "--rig", tmp_path / "head.npz", "-o", tmp_path / "set")
    assert out.returncode == 2 and "browDownLeft" in out.stderr and not (tmp_path / "set").exists()


def test_cli_errors_are_one_line_with_status_2(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig")
    (folder / "neutral.obj").unlink()
    out = run("rig", "import", folder, "-o", tmp_path / "x.npz")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "no neutral.obj" in out.stderr
    assert not (tmp_path / "x.npz").exists()
    out = run("rig", "export", tmp_path / "missing.npz", "-o", tmp_path / "x.glb")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "rig file not found" in out.stderr


def test_cli_template_and_export(tmp_path, obj_head):
    folder = obj_head.write(tmp_path / "rig", names={"jawOpen": "mouth_open"})
    out = run("rig", "import", folder, "-o", tmp_path / "x.npz")
    assert out.returncode == 2 and "--write-mapping-template" in out.stderr
    out = run("rig", "import", folder, "--write-mapping-template", tmp_path / "map.toml")
    assert out.returncode == 0, out.stderr
    assert "'mouth_open'" in (tmp_path / "map.toml").read_text()
    out = run("rig", "import", folder, "--mapping", tmp_path / "map.toml", "-o", tmp_path / "x.npz")
    assert out.returncode == 0, out.stderr
    out = run("rig", "export", tmp_path / "x.npz", "-o", tmp_path / "x.glb")
    assert out.returncode == 0, out.stderr
    back = import_rig(tmp_path / "x.glb").rig
    rig = FaceRig.load(tmp_path / "x.npz")
    assert np.array_equal(back.deltas, rig.deltas) and back.au_mapping_toml == rig.au_mapping_toml
    assert back.version == rig.version


def test_a_rig_file_with_a_bad_own_mapping_is_refused(imported, tmp_path):
    arrays = dict(imported.arrays)
    arrays["au_mapping_toml"] = np.asarray('schema = 1\n[au.26]\nboth = { jaw_drop = 1.0 }\n')
    with pytest.raises(RigError, match=r"array 'au_mapping_toml' is not a usable AU mapping: .*AU26: jaw_drop"):
        FaceRig.from_arrays(arrays, source="own.npz")
    arrays["au_mapping_toml"] = np.asarray("schema = [")
    with pytest.raises(RigError, match="array 'au_mapping_toml' is not a usable AU mapping: .* not valid TOML"):
        FaceRig.from_arrays(arrays, source="own.npz")


def test_a_rig_without_a_mapping_and_with_foreign_names_says_how_to_get_one(imported):
    from dataclasses import replace

    rig = replace(imported.rig, target_names=("a", "b", "c", "d", "e"), au_mapping_toml="")
    with pytest.raises(FACSError, match="--write-mapping-template"):
        AUMapping.for_rig(rig)
