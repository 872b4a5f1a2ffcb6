"""Output folders are written whole or not at all; stale files of an earlier run do not survive."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hexfem.files import MANIFEST, atomic_dir


def _write(folder, names):
    with atomic_dir(folder) as tmp:
        for name in names:
            (tmp / name).write_text(name)


def test_a_second_output_removes_what_the_first_wrote_and_it_did_not(tmp_path):
    out = tmp_path / "out"
    _write(out, ["a.dxf", "b.step", "c.stl"])
    (out / "notes.txt").write_text("mine")  # the user's own file
    _write(out, ["a.dxf"])
    assert sorted(p.name for p in out.iterdir()) == sorted(["a.dxf", "notes.txt", MANIFEST])
    assert json.loads((out / MANIFEST).read_text())["files"] == ["a.dxf"]


def test_a_failed_output_leaves_the_folder_as_it_was(tmp_path):
    out = tmp_path / "out"
    _write(out, ["a.dxf", "b.step"])
    with pytest.raises(RuntimeError):
        with atomic_dir(out) as tmp:
            (tmp / "a.dxf").write_text("new")
            raise RuntimeError("half way")
    assert (out / "a.dxf").read_text() == "a.dxf" and (out / "b.step").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left


def test_a_manifest_never_reaches_outside_its_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "precious").write_text("keep")
    (out / MANIFEST).write_text(json.dumps({"files": ["../precious", "/etc/passwd", "x"]}))
    _write(out, ["y"])
    assert (tmp_path / "precious").read_text() == "keep"


def test_fabricate_without_stl_and_step_leaves_none_behind(tmp_path):
    def hexfem(*args):
        return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True,
                              text=True)

    net = tmp_path / "net.obj"
    assert hexfem("grid", "--n", "6", "--side", "3", "-o", str(net), "-q").returncode == 0
    fab = tmp_path / "fab"
    assert hexfem("fabricate", str(net), "-o", str(fab), "-q").returncode == 0, "first"
    first = [p.relative_to(fab).as_posix() for p in fab.rglob("*")]
    assert "assembly.step" in first and any(n.startswith("joints/") and n.endswith(".stl")
                                            for n in first), first
    proc = hexfem("fabricate", str(net), "-o", str(fab), "--no-stl", "--no-step", "-q")
    assert proc.returncode == 0, proc.stderr
    left = [p.relative_to(fab).as_posix() for p in fab.rglob("*")]
    assert not [n for n in left if n.endswith((".step", ".stl"))], left
    assert any(n.endswith(".dxf") for n in left), left
