"""``facsim validate`` as a researcher runs it (a subprocess), and the package's public surface."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import stimuli.protocol

FACSIM = [sys.executable, "-m", "facsim"]
ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return subprocess.run(FACSIM + [str(a) for a in args], capture_output=True, text=True, cwd=ROOT, timeout=300)


def test_validate_shipped_protocols():
    names = ["alkawaz2015", "emfacs-basic6", "continua", "domain-map"]
    p = run("validate", *(f"protocols/{n}.toml" for n in names))
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert len(lines) == 4
    for name, count, line in zip(names, (21, 38, 28, 25), lines):
        assert re.fullmatch(rf"protocols/{name}\.toml: valid; protocol sha256 [0-9a-f]{{64}}; {count} stimuli "
                            r"\(study '[^']+'\)", line), line
    digest = re.search(r"[0-9a-f]{64}", lines[0]).group(0)
    assert digest == stimuli.protocol.load_protocol(ROOT / "protocols/alkawaz2015.toml").hash


def test_validate_reports_every_problem_and_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('facsim_protocol = 1\n[study]\nname = "t"\n[stimuli]\nsize = 8\n'
                   '[[stimuli.blocks]]\ndesign = "factorial"\nexpressions = ["fear"]\nintensty = [1]\n'
                   'aus = [["99"]]\n')
    good = ROOT / "protocols/continua.toml"
    p = run("validate", bad, good)
    assert p.returncode == 2
    err = p.stderr.splitlines()
    assert err[:3] == [
        f"{bad}:5: stimuli.size: must be at least 16, got 8",
        f"{bad}:9: stimuli.blocks[0].intensty: unknown key `intensty`; did you mean 'intensities'?",
        f"{bad}:10: stimuli.blocks[0].aus[0][0]: " + err[2].split(": ", 2)[2],
    ]
    assert "unknown AU code 99" in err[2]
    assert err[3] == f"{bad}: 3 problems"
    assert "continua.toml: valid" in p.stdout  # the good file is still checked


def test_validate_is_listed_in_the_help():
    p = run("--help")
    assert p.returncode == 0 and "validate" in p.stdout


def test_every_public_name_resolves_and_the_error_is_a_facsim_error():
    for name in stimuli.protocol.__all__:
        assert getattr(stimuli.protocol, name) is not None
    assert issubclass(stimuli.protocol.ProtocolError, stimuli.FacsimError)


def test_importing_the_protocol_package_does_not_load_opengl():
    code = "import sys, stimuli.protocol; print('moderngl' in sys.modules)"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "False"
