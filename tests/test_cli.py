"""The facsim command line, run as a researcher runs it (a subprocess), including every bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from stimuli.output import read_image

FACSIM = [sys.executable, "-m", "facsim"]


def run(*args, env=None, cwd=None):
    return subprocess.run(FACSIM + [str(a) for a in args], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=300)


def test_console_script_renders(tmp_path):
    script = Path(sys.executable).with_name("facsim")
    assert script.exists(), "the facsim console command is not installed beside this Python"
    out = tmp_path / "happy.png"
    p = subprocess.run([str(script), "render", "--expression", "happiness:0.8", "--recipes", "emfacs", "--au", "12C",
                        "--au", "L14A", "--view", "three-quarter-left", "--size", "64", "-o", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    pixels, meta = read_image(out)
    assert pixels.shape == (64, 64, 3)
    assert meta["render"]["view"] == "three-quarter-left"
    assert {"12", "L14"} <= set(meta["face"]["au_weights"])


def test_map_point_and_sidecar(tmp_path):
    out = tmp_path / "map.png"
    p = run("render", "--map", "0.4,-0.7", "--size", "32", "--sidecar", "-o", out)
    assert p.returncode == 0, p.stderr
    _, meta = read_image(out)
    assert meta["face"]["expression_weights"] == {"happiness": 0.0, "anger": 0.7, "sadness": 0.4, "fear": 0.0}
    assert (tmp_path / "map.png.json").exists()


def test_map_poles_are_configurable(tmp_path):
    out = tmp_path / "pole.png"
    p = run("render", "--recipes", "emfacs", "--map", "0,1", "--poles", "surprise,disgust,sadness,fear",
            "--size", "32", "-o", out)
    assert p.returncode == 0, p.stderr
    _, meta = read_image(out)
    assert meta["face"]["expression_weights"]["surprise"] == 1.0
    assert meta["face"]["shape_weights"]["jawOpen"] > 0  # surprise's AU26
    p = run("render", "--map", "0,1", "--poles", "joy,anger,sadness,fear", "-o", tmp_path / "bad.png")
    assert p.returncode == 2 and "happiness" in p.stderr


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".glb"])
def test_mesh_export(tmp_path, suffix):
    import trimesh

    out = tmp_path / f"face{suffix}"
    p = run("mesh", "--expression", "fear", "-o", out)
    assert p.returncode == 0, p.stderr
    mesh = trimesh.load(out, process=False, maintain_order=True, force="mesh")
    from stimuli import FaceRig

    assert len(mesh.vertices) == FaceRig.default().n_vertices


def test_skin_list():
    p = run("skin", "list")
    assert p.returncode == 0, p.stderr
    for name in ("ita-very-light", "ita-light", "ita-intermediate", "ita-tan", "ita-brown", "ita-dark"):
        assert name in p.stdout
    assert "ITA" in p.stdout


def test_lists():
    p = run("au", "list")
    assert p.returncode == 0, p.stderr
    assert "Inner Brow Raiser" in p.stdout and "Lip Corner Puller" in p.stdout
    p = run("expressions", "list")
    assert p.returncode == 0 and "alkawaz2015" in p.stdout and "emfacs" in p.stdout
    p = run("expressions", "list", "--recipes", "emfacs")
    assert p.returncode == 0 and "contempt" in p.stdout and "alkawaz2015" not in p.stdout


@pytest.mark.parametrize("args, needle", [
    (["--au", "99"], "unknown"),
    (["--au", "12F"], "A"),
    (["--au", "12:1.5"], "1.5"),
    (["--expression", "joy"], "happiness"),
    (["--recipes", "nope", "--expression", "anger"], "alkawaz2015"),
    (["--view", "upside-down"], "three-quarter-left"),
    (["--light", "disco"], "neutral"),
    (["--map", "2,0"], "[-1, 1]"),
    (["--size", "3"], "size"),
    (["--skin", "preset:nope"], "ita-intermediate"),
    (["--skin", "L=120,a=0,b=0"], "L*"),
    (["--tint", "ears:da=+3"], "cheeks"),
    (["--tint", "anger-flush:2"], "0..1"),
])
def test_bad_face_input_is_named_and_writes_nothing(tmp_path, args, needle):
    out = tmp_path / "x.png"
    p = run("render", *args, "-o", out)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []


def test_unwritable_output(tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    p = run("render", "--size", "32", "-o", blocker / "out.png")
    assert p.returncode == 2 and str(blocker) in p.stderr
    p = run("render", "--size", "32", "-o", tmp_path / "face.bmp")
    assert p.returncode == 2 and ".png" in p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["file.txt"]


def test_corrupt_rig_file_is_named(tmp_path):
    rig = tmp_path / "broken.npz"
    rig.write_bytes(b"PK\x03\x04 not really a zip")
    out = tmp_path / "x.png"
    p = run("render", "--rig", rig, "--size", "32", "-o", out)
    assert p.returncode == 2 and "broken.npz" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()


def test_head_and_eye_aus(tmp_path):
    out = tmp_path / "turn.png"
    p = run("render", "--au", "51", "--au", "61C", "--size", "32", "-o", out)
    assert p.returncode == 0, p.stderr
    _, meta = read_image(out)
    assert meta["face"]["head_pose"]["yaw_deg"] != 0
    assert any(k.startswith("eyeLook") for k in meta["face"]["shape_weights"])


def test_missing_egl_names_the_debian_packages(tmp_path):
    env = dict(os.environ, __EGL_VENDOR_LIBRARY_FILENAMES=str(tmp_path / "no-such-vendor.json"))
    out = tmp_path / "x.png"
    p = run("render", "--size", "32", "-o", out, env=env)
    assert p.returncode == 2
    assert "libegl1 libgl1 libgl1-mesa-dri" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()


def imported_by(*args) -> set[str]:
    """Every module in ``sys.modules`` once ``python -m facsim ARGS`` has run (in a fresh interpreter)."""
    code = ("import io, json, runpy, sys\n"
            f"sys.argv = ['facsim', *{[str(a) for a in args]!r}]\n"
            "out, sys.stdout = sys.stdout, io.StringIO()\n"
            "try:\n    runpy.run_module('facsim', run_name='__main__')\n"
            "except SystemExit as exc:\n    status = exc.code\n"
            "sys.stdout = out\nprint(json.dumps([status, sorted(sys.modules)]))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    status, modules = json.loads(p.stdout)
    assert status == 0, p.stderr[-2000:]
    return set(modules)


HEAVY = ("numpy", "pydantic", "pandas", "scipy", "statsmodels", "matplotlib", "moderngl", "OpenImageIO",
         "sqlalchemy", "starlette")


def test_version_is_printed_and_in_the_help():
    import tomllib

    from stimuli.versions import facsim_version

    expected = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]["version"]
    assert facsim_version() == expected
    p = run("--version")
    assert p.returncode == 0 and p.stdout.strip() == f"facsim {expected}", (p.stdout, p.stderr)
    p = run("--help")
    assert p.returncode == 0 and f"facsim {expected}:" in p.stdout and "--version" in p.stdout


def test_help_lists_every_command_and_imports_no_heavy_library():
    p = run("--help")
    from facsim.cli import COMMANDS

    for command in COMMANDS:
        assert f"    {command.name}" in p.stdout, command.name
    modules = imported_by("--help")
    assert not {m.split(".")[0] for m in modules} & set(HEAVY), sorted(modules)
    assert not {m for m in modules if m.startswith(("stimuli", "study", "analysis"))}, sorted(modules)


def test_a_command_imports_only_its_own_module():
    modules = imported_by("expressions", "list")
    assert "stimuli.commands" in modules
    assert not {"study.commands", "analysis.commands", "facsim.commands", "stimuli.sets.commands"} & modules
    assert not {m.split(".")[0] for m in modules} & {"pandas", "scipy", "statsmodels", "moderngl", "sqlalchemy"}
    assert "analysis.commands" in imported_by("analyse", "--help")


def test_the_command_table_matches_what_the_modules_register():
    import argparse

    from facsim.cli import ALL, COMMANDS, build_parser

    sub = next(a for a in build_parser(ALL)._actions if isinstance(a, argparse._SubParsersAction))
    assert [(a.dest, a.help) for a in sub._choices_actions] == [(c.name, c.help) for c in COMMANDS]
    for command in COMMANDS:
        lazy = next(a for a in build_parser(command.name)._actions if isinstance(a, argparse._SubParsersAction))
        assert sorted(lazy.choices) == sorted(c.name for c in COMMANDS)
        assert lazy.choices[command.name].format_help() == sub.choices[command.name].format_help()


def test_a_reader_that_stops_early_gets_no_traceback():
    with subprocess.Popen(FACSIM + ["au", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE) as p:
        p.stdout.close()  # as `facsim au list | head -1` does once it has its line
        err = p.stderr.read().decode()
        status = p.wait(timeout=120)
    assert status == 141 and "Traceback" not in err and "BrokenPipeError" not in err, (status, err)
