"""Packaging: the build finds REBOUND(x) without importing them; one librebound at run time."""

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

import ringplug
from ringplug import _lib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_build_paths_found_without_importing_rebound_or_reboundx():
    # Inside pip's isolated build environment `import reboundx` fails (its library's
    # baked RUNPATHs point elsewhere), so setup.py must locate everything from the
    # distributions' metadata.  Poison both imports and ask setup.py's locator.
    script = textwrap.dedent(
        f"""
        import builtins, json, sys
        real_import = builtins.__import__
        def guarded(name, *args, **kwargs):
            if name.split(".")[0] in ("rebound", "reboundx"):
                raise ImportError("the build imported " + name)
            return real_import(name, *args, **kwargs)
        builtins.__import__ = guarded
        sys.argv = ["setup.py", "--version"]
        import setuptools
        setuptools.setup = lambda **kwargs: None   # only the locator, no build
        ns = {{"__name__": "not_main", "__file__": {os.path.join(ROOT, "setup.py")!r}}}
        exec(open({os.path.join(ROOT, "setup.py")!r}).read(), ns)
        print(json.dumps(ns["_rebound_build_paths"]()))
        """
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    found = json.loads(out.stdout.strip().splitlines()[-1])
    headers = {h for d in found["include_dirs"] for h in os.listdir(d)}
    assert {"rebound.h", "reboundx.h"} <= headers
    names = [os.path.basename(p) for p in found["libraries"]]
    assert names[0].startswith("librebound") and names[1].startswith("libreboundx")
    assert all(os.path.isfile(p) for p in found["libraries"])
    assert found["rebound_version"] == importlib.metadata.version("rebound")
    assert found["reboundx_version"] == importlib.metadata.version("reboundx")


def test_one_librebound_is_loaded():
    with open("/proc/self/maps") as fh:
        files = _lib.loaded_librebound_files(fh.read())
    assert len(files) == 1, files


def test_two_librebound_copies_are_recognised():
    so = ".cpython-311-x86_64-linux-gnu.so"
    maps = (
        f"7f00-7f01 r-xp 00000000 08:01 1 /a/site-packages/librebound{so}\n"
        f"7f02-7f03 r--p 00000000 08:01 1 /a/site-packages/librebound{so}\n"
        f"7f04-7f05 r-xp 00000000 08:01 2 /a/site-packages/libreboundx{so}\n"
        f"7f06-7f07 r-xp 00000000 08:01 3 /b/site-packages/librebound{so}\n"
        "7f08-7f09 rw-p 00000000 00:00 0\n"
    )
    assert _lib.loaded_librebound_files(maps) == [
        f"/a/site-packages/librebound{so}",
        f"/b/site-packages/librebound{so}",
    ]


@pytest.mark.skipif(shutil.which("readelf") is None, reason="readelf (binutils) not installed")
def test_library_finds_rebound_relative_to_itself():
    out = subprocess.run(["readelf", "-d", _lib._find_library()], capture_output=True,
                         text=True, check=True).stdout
    needed = [line.split("[")[1].rstrip("]") for line in out.splitlines() if "(NEEDED)" in line]
    assert any(n.startswith("librebound.") for n in needed)
    assert any(n.startswith("libreboundx.") for n in needed)
    runpath = next(line for line in out.splitlines() if "RUNPATH" in line or "RPATH" in line)
    assert "$ORIGIN/.." in runpath


def test_version_has_one_source():
    assert ringplug.__version__ == importlib.metadata.version("ringplug")


def test_importing_the_uncompiled_source_tree_uses_the_installed_library(tmp_path) -> None:
    # A user who installed with 'pip install .' and runs Python from the clone imports
    # the bare source tree: it uses the installed library of the same version, and
    # says what happened when there is none of that version.
    tree = tmp_path / "clone"
    shutil.copytree(os.path.join(ROOT, "ringplug"), tree / "ringplug",
                    ignore=shutil.ignore_patterns("*.so", "__pycache__"))
    (tree / "csrc").mkdir()
    # 'pip install .' leaves this in the clone; the current directory finds it first
    egg = tree / "ringplug.egg-info"
    egg.mkdir()
    (egg / "PKG-INFO").write_text(f"Metadata-Version: 2.1\nName: ringplug\n"
                                  f"Version: {ringplug.__version__}\n")
    (egg / "SOURCES.txt").write_text("ringplug/__init__.py\n")
    code = "import ringplug, ringplug._lib as L; print(ringplug.__file__); print(L.lib._name)"
    res = subprocess.run([sys.executable, "-c", code], cwd=tree, capture_output=True,
                         text=True)
    installed = importlib.metadata.distribution("ringplug")
    editable = not any(f.name.startswith("_libringplug") for f in installed.files or ())
    if editable:  # a development install has no library of its own in site-packages
        assert res.returncode != 0 and "source tree" in res.stderr, res.stderr
    else:
        assert res.returncode == 0, res.stderr
        here, libname = res.stdout.split()
        assert here.startswith(str(tree)) and not libname.startswith(str(tree))
    (tree / "ringplug" / "_version.py").write_text('__version__ = "0.0.0.other"\n')
    res = subprocess.run([sys.executable, "-c", "import ringplug"], cwd=tree,
                         capture_output=True, text=True)
    assert res.returncode != 0
    assert "source tree" in res.stderr and "another directory" in res.stderr
