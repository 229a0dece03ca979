"""``facsim stimuli`` and ``facsim manifest merge`` run as a researcher runs them (subprocesses): kill -9 and
Ctrl-C mid-set then resume, shards then merge, refusals before any work, a full disk."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas.testing as pdt
import pytest

from stimuli.sets import manifest as mf

FACSIM = [sys.executable, "-m", "facsim"]
PROTOCOLS = Path(__file__).resolve().parents[1] / "protocols"

SMALL = """
facsim_protocol = 1
[study]
name = "sets-cli"
[stimuli]
size = 32
[[stimuli.blocks]]
design = "factorial"
expressions = ["neutral", "anger", "fear", "happiness", "sadness"]
intensities = [0.5, 1.0]
"""  # 9 images

# 2 sizes x 2 views x (6 emotions x 4 intensities + neutral) = 100 images: a few seconds, long enough to kill
LARGER = """
facsim_protocol = 1
[study]
name = "sets-kill"
[stimuli]
recipes = "emfacs"
[[stimuli.blocks]]
design = "factorial"
expressions = ["neutral", "anger", "disgust", "fear", "happiness", "sadness", "surprise"]
intensities = [0.25, 0.5, 0.8, 1.0]
sizes = [64, 128]
views = ["frontal", "three-quarter-left"]
"""


def facsim(*args, **kw):
    kw.setdefault("timeout", 300)
    return subprocess.run(FACSIM + [str(a) for a in args], capture_output=True, text=True, stdin=subprocess.DEVNULL,
                          **kw)


def protocol(tmp_path, text=SMALL, name="p.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def set_files(folder: Path) -> dict:
    """Every file of a set folder but the lock, by relative path."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*")
            if p.is_file() and p.name != ".facsim-stimuli.lock"}


def assert_same_files(a: Path, b: Path) -> None:
    fa, fb = set_files(a), set_files(b)
    assert sorted(fa) == sorted(fb), (sorted(set(fa) - set(fb)), sorted(set(fb) - set(fa)))
    differ = sorted(k for k in fa if fa[k] != fb[k])
    assert not differ, differ


def assert_consistent(folder: Path) -> int:
    """Both manifest files list only complete images (file present, SHA-256 as listed, sidecar present);
    returns how many images they list together."""
    import hashlib

    ids = set()
    for path in (folder / "manifest.csv", folder / "manifest.parquet"):
        if not path.exists():  # a kill between the two files' first writes
            continue
        for r in mf.read_manifest(path).to_dict("records"):
            assert hashlib.sha256((folder / r["file"]).read_bytes()).hexdigest() == r["sha256"]
            assert (folder / mf.sidecar_file(r["file"])).is_file()
            ids.add(r["id"])
    return len(ids)  # what a resumed run keeps


def listed(folder: Path) -> int:
    try:
        return max(0, len((folder / "manifest.csv").read_text().splitlines()) - 1)
    except OSError:
        return 0


def run_until(args, folder: Path, at_least: int, sig: int, *, listed_at_least: int = 0):
    """Start the command in its own process group, wait until ``at_least`` images exist (and the manifest
    lists ``listed_at_least``), send ``sig`` to it."""
    proc = subprocess.Popen(FACSIM + [str(a) for a in args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    images = folder / "images"
    while time.monotonic() < deadline and proc.poll() is None:
        if (images.is_dir() and sum(1 for p in images.iterdir() if p.suffix == ".png") >= at_least
                and listed(folder) >= listed_at_least):
            break
        time.sleep(0.01)
    assert proc.poll() is None, f"the run ended before it could be stopped: {proc.communicate()}"
    if sig == signal.SIGKILL:
        os.killpg(proc.pid, signal.SIGKILL)  # the command and its workers, as a batch scheduler would
    else:
        os.kill(proc.pid, sig)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


@pytest.fixture(scope="module")
def larger(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("larger")
    path = protocol(tmp, LARGER)
    p = facsim("stimuli", path, "-o", tmp / "whole", "--jobs", "1")
    assert p.returncode == 0, p.stderr
    assert "100 images" in p.stdout
    return path, tmp / "whole"


@pytest.mark.slow
def test_kill_9_mid_set_then_resume_equals_an_uninterrupted_run(larger, tmp_path):
    path, whole = larger
    out = tmp_path / "killed"
    # killed once the manifest has been rewritten mid-run, so the resumed run keeps some images
    code, _, _ = run_until(["stimuli", path, "-o", out, "--jobs", "2", "--manifest-every", "0.3"], out, 20,
                           signal.SIGKILL, listed_at_least=5)
    assert code == -signal.SIGKILL
    complete = assert_consistent(out)
    assert 5 <= complete < 100
    p = facsim("stimuli", path, "-o", out, "--jobs", "2")
    assert p.returncode == 0, p.stderr
    assert f"({100 - complete} rendered, {complete} already complete)" in p.stdout
    pdt.assert_frame_equal(mf.read_manifest(out), mf.read_manifest(whole))
    assert_same_files(out, whole)  # same ids, same bytes (1 worker there, 2 here), no leftovers


def _session(sid: int) -> list[int]:
    """Processes still alive in session ``sid`` (Linux /proc)."""
    alive = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # fields: state ppid pgrp session ...
            alive.append(int(stat.parent.name))
    return alive


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killing_only_the_command_leaves_no_worker_behind(larger, tmp_path):
    path, _ = larger
    out = tmp_path / "orphans"
    proc = subprocess.Popen(FACSIM + ["stimuli", str(path), "-o", str(out), "--jobs", "2"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not ((out / "images").is_dir() and any((out / "images").glob("*.png"))):
        time.sleep(0.01)
    assert proc.poll() is None
    os.kill(proc.pid, signal.SIGKILL)  # the command only, not its workers
    proc.wait()
    deadline = time.monotonic() + 10
    while _session(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _session(proc.pid) == []
    assert assert_consistent(out) < 100


@pytest.mark.slow
def test_ctrl_c_stops_cleanly(larger, tmp_path):
    path, whole = larger
    out = tmp_path / "stopped"
    code, _, err = run_until(["stimuli", path, "-o", out, "--jobs", "2"], out, 10, signal.SIGINT)
    assert code == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert 10 <= assert_consistent(out) < 100
    assert not [p for p in out.rglob(".*") if p.name != ".facsim-stimuli.lock"]  # nothing half-written
    p = facsim("stimuli", path, "-o", out)
    assert p.returncode == 0, p.stderr
    assert_same_files(out, whole)


def test_sigterm_stops_cleanly_too(larger, tmp_path):
    path, _ = larger
    out = tmp_path / "term"
    code, _, err = run_until(["stimuli", path, "-o", out], out, 5, signal.SIGTERM)
    assert code == 130 and "interrupted" in err, err
    assert assert_consistent(out) >= 5  # the image in progress was finished


def shipped(tmp_path, name: str, size: int = 48) -> Path:
    """A shipped protocol, at a test-sized image size (its only change)."""
    text = (PROTOCOLS / name).read_text()
    assert "size = 512" in text
    return protocol(tmp_path, text.replace("size = 512", f"size = {size}"), name)


@pytest.mark.parametrize("name", sorted(p.name for p in PROTOCOLS.glob("*.toml")))
def test_every_shipped_protocol_plans(name):
    from stimuli.protocol import expand, load_protocol
    from stimuli.sets.render_set import plan_set

    proto = load_protocol(PROTOCOLS / name)
    plan = plan_set(expand(proto), PROTOCOLS / "no-such-folder", protocol_hash=proto.hash)
    assert plan.n_design == len(plan.todo) > 0 and not plan.kept


@pytest.mark.slow
def test_shards_merged_equal_a_single_run(tmp_path):
    path = shipped(tmp_path, "alkawaz2015.toml")  # 21 images
    assert facsim("stimuli", path, "-o", tmp_path / "single").returncode == 0
    for i in range(2):
        p = facsim("stimuli", path, "-o", tmp_path / f"part{i}", "--shard", f"{i}/2")
        assert p.returncode == 0, p.stderr
    p = facsim("manifest", "merge", tmp_path / "part0", tmp_path / "part1", "-o", tmp_path / "merged")
    assert p.returncode == 0, p.stderr
    assert "21 images from 2 parts" in p.stdout
    pdt.assert_frame_equal(mf.read_manifest(tmp_path / "merged"), mf.read_manifest(tmp_path / "single"))
    assert_same_files(tmp_path / "merged", tmp_path / "single")
    # a damaged part is refused, naming the file
    frame = mf.read_manifest(tmp_path / "part1")
    (tmp_path / "part1" / frame.loc[0, "file"]).write_bytes(b"x")
    p = facsim("manifest", "merge", tmp_path / "part0", tmp_path / "part1", "-o", tmp_path / "again")
    assert p.returncode == 2 and frame.loc[0, "file"] in p.stderr and "SHA-256" in p.stderr


def test_an_invalid_protocol_reports_every_problem_and_renders_nothing(tmp_path):
    path = protocol(tmp_path, SMALL.replace('"fear"', '"feer"').replace("size = 32", "size = 32\nsamplez = 4"))
    p = facsim("stimuli", path, "-o", tmp_path / "out")
    assert p.returncode == 2
    assert "feer" in p.stderr and "samplez" in p.stderr and "nothing was rendered" in p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "out").exists()


def test_a_large_design_needs_yes(tmp_path):
    path = protocol(tmp_path)
    p = facsim("stimuli", path, "-o", tmp_path / "out", "--max-images", "5")
    assert p.returncode == 2
    assert "9 images" in p.stderr and "--yes" in p.stderr and not (tmp_path / "out").exists()
    p = facsim("stimuli", path, "-o", tmp_path / "out", "--max-images", "5", "--yes")
    assert p.returncode == 0, p.stderr


@pytest.mark.parametrize("answer, code", [("n", 2), ("y", 0)])
def test_on_a_terminal_a_large_design_asks(tmp_path, answer, code):
    import pty

    path = protocol(tmp_path)
    master, slave = pty.openpty()
    proc = subprocess.Popen(FACSIM + ["stimuli", str(path), "-o", str(tmp_path / "out"), "--max-images", "5"],
                            stdin=slave, stdout=slave, stderr=slave, close_fds=True)
    os.close(slave)
    seen = b""
    while b"[y/N]" not in seen:
        seen += os.read(master, 1024)
    assert b"9 images" in seen
    os.write(master, answer.encode() + b"\n")
    assert proc.wait(timeout=300) == code
    os.close(master)
    assert (tmp_path / "out" / "manifest.csv").exists() == (code == 0)


def test_another_protocols_set_is_refused_unless_replaced(tmp_path):
    first = protocol(tmp_path)  # 9 images
    other = protocol(tmp_path, SMALL.replace('name = "sets-cli"', 'name = "other"')
                     .replace('["neutral", "anger", "fear", "happiness", "sadness"]', '["neutral", "happiness"]')
                     .replace("[0.5, 1.0]", "[0.75]"), "other.toml")  # neutral (also in the first) + 1 new
    out, fresh = tmp_path / "set", tmp_path / "fresh"
    assert facsim("stimuli", first, "-o", out).returncode == 0
    before = set_files(out)
    p = facsim("stimuli", other, "-o", out)
    assert p.returncode == 2, p.stderr
    err = p.stderr.strip()
    assert "\n" not in err and err.startswith("facsim: error: "), err
    assert f"{out} holds the stimulus set of another protocol" in err and "8 of whose images" in err
    assert "--replace" in err and "nothing was written" in err
    assert set_files(out) == before  # the first set is whole: manifest, images, sidecars
    p = facsim("stimuli", other, "-o", out, "--replace")
    assert p.returncode == 0, p.stderr
    assert "1 rendered, 1 already complete" in p.stdout and "8 image(s) of the earlier set were removed" in p.stderr
    assert facsim("stimuli", other, "-o", fresh).returncode == 0
    assert_same_files(out, fresh)  # exactly the other protocol's set: no orphaned image or sidecar
    assert assert_consistent(out) == 2


def test_a_grown_design_of_the_same_folder_needs_no_replace(tmp_path):
    first = protocol(tmp_path)
    grown = protocol(tmp_path, SMALL.replace("[0.5, 1.0]", "[0.5, 0.75, 1.0]"), "grown.toml")
    out = tmp_path / "set"
    assert facsim("stimuli", first, "-o", out).returncode == 0
    p = facsim("stimuli", grown, "-o", out)
    assert p.returncode == 0, p.stderr
    assert "4 rendered, 9 already complete" in p.stdout and "earlier" not in p.stderr


def test_a_bad_shard_is_refused(tmp_path):
    p = facsim("stimuli", protocol(tmp_path), "-o", tmp_path / "out", "--shard", "2/2")
    assert p.returncode == 2 and "I/N" in p.stderr and not (tmp_path / "out").exists()


def test_an_unwritable_folder_is_a_clear_error(tmp_path):
    path = protocol(tmp_path)
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    p = facsim("stimuli", path, "-o", blocker / "out")
    assert p.returncode == 2 and str(blocker) in p.stderr and "Traceback" not in p.stderr


def _can_mount_tmpfs() -> bool:
    if not shutil.which("unshare") or os.geteuid() != 0:
        return False
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
                           capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(not _can_mount_tmpfs(), reason="needs root and mount namespaces to make a small tmpfs")
@pytest.mark.slow
def test_a_full_disk_is_a_clear_error_and_the_manifest_stays_consistent(tmp_path):
    small = protocol(tmp_path)
    bigger = protocol(tmp_path, SMALL.replace("[0.5, 1.0]", "[0.25, 0.5, 0.8, 1.0]"), "bigger.toml")  # 17 images
    single = tmp_path / "single"
    assert facsim("stimuli", bigger, "-o", single).returncode == 0
    mnt, kept = tmp_path / "mnt", tmp_path / "kept"
    mnt.mkdir()
    checker = tmp_path / "check.py"
    checker.write_text(f"import sys\nsys.path.insert(0, {str(Path(__file__).parent)!r})\nimport test_sets_cli as t\n"
                       f"from pathlib import Path\nprint('listed', t.assert_consistent(Path({str(mnt / 'set')!r})))\n")
    cmd = " ".join(FACSIM)
    script = " && ".join([
        f"mount -t tmpfs -o size=16m tmpfs {mnt}",
        f"{cmd} stimuli {small} -o {mnt}/set",                       # 9 images fit
        f"avail=$(df -k --output=avail {mnt} | tail -1)",
        f"dd if=/dev/zero of={mnt}/filler bs=1k count=$((avail - 180)) 2> /dev/null",  # leave ~180 KB
        f"{{ {cmd} stimuli {bigger} -o {mnt}/set > {tmp_path}/out1 2> {tmp_path}/err1; "
        f"echo $? > {tmp_path}/rc1; true; }}",
        f"{sys.executable} {checker}",
        f"rm {mnt}/filler",
        f"{cmd} stimuli {bigger} -o {mnt}/set",
        f"cp -a {mnt}/set {kept}",
    ])
    p = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    err = (tmp_path / "err1").read_text()
    assert (tmp_path / "rc1").read_text().strip() == "2", err
    assert "disk is full" in err and "No space left on device" in err and "run the command again" in err, err
    assert "Traceback" not in err
    listed = int(p.stdout.split("listed")[1].split()[0])
    assert 9 <= listed < 17, err
    pdt.assert_frame_equal(mf.read_manifest(kept), mf.read_manifest(single))
    assert_same_files(kept, single)


def test_help_lists_the_commands():
    p = facsim("--help")
    assert "stimuli" in p.stdout and "manifest" in p.stdout
    p = facsim("stimuli", "--help")
    assert "--shard" in p.stdout and "--jobs" in p.stdout and "--max-images" in p.stdout
