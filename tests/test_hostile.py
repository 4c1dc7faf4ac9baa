"""Hostile and careless input, and faults, through the CLI and the Python API.

Every bad input must give: a non-zero exit status (CLI) or the documented exception
(API); exactly one line on stderr and no Python traceback; no output file created or
changed.  Every fault (SIGTERM, a full disk, a second writer, a closed pipe) must
leave the last checkpoint intact, and resuming it must reproduce an uninterrupted run
bit for bit.

The CLI cases run as real subprocesses (``python -m ringplug.cli``), several at a
time (a module fixture starts them all in a thread pool, the parametrised tests
read their results), on a tiny scene: 80 particles in a 50 x 50 m box, 1/2 orbit.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import math
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import rebound
import scipy.constants

import ringplug
from ringplug import io, sweep
from ringplug.patch import Patch, PatchConfig, config_from_mapping, load_config

# 80 particles, 1/2 orbit (period 32,270 s): well under a second of integration.
TINY = {"box_x": 50.0, "box_y": 50.0, "tau0": 0.1, "orbits": 0.5, "output_every": 1613.5,
        "checkpoint_every": 4034.0, "snapshot_every": 4034.0, "seed": 1}
PERIOD = 2 * math.pi / 1.947053e-4  # s, close enough to time the fault tests
PY = [sys.executable, "-m", "ringplug.cli"]


def toml(d: dict) -> str:
    return PatchConfig(**d).to_toml()


def state(directory: Path) -> dict[str, tuple[int, str]]:
    """Every file under ``directory`` with its size and SHA-256 (dirs as 'dir')."""
    out = {}
    for p in sorted(directory.rglob("*")):
        rel = str(p.relative_to(directory))
        if p.is_dir():
            out[rel] = (0, "dir")
        elif not p.is_file():  # a FIFO: reading it would block
            out[rel] = (0, "special")
        else:
            out[rel] = (p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def one_error_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{stderr}"
    return lines[0]


# ------------------------------------------------------------------ assets ---
@pytest.fixture(scope="module")
def assets(tmp_path_factory) -> Path:
    """A complete tiny run (good.h5), its configuration, a foreign HDF5 file."""
    d = tmp_path_factory.mktemp("assets")
    (d / "tiny.toml").write_text(toml(TINY))
    Patch(**TINY, progress=False).run(d / "good.h5", progress=False)
    with h5py.File(d / "foreign.h5", "w") as f:
        f.attrs["format"] = "something else"
        f["x"] = np.arange(3.0)
    return d


def corrupt(path: Path, offset: int, data: bytes) -> None:
    with open(path, "r+b") as fh:
        fh.seek(offset)
        fh.write(data)


def chunk_offset(path: Path, dataset: str) -> int:
    with h5py.File(path) as f:
        d = f[dataset]
        return d.id.get_chunk_info(0).byte_offset if d.chunks else d.id.get_offset()


def _edit(path: Path, how: str) -> None:
    with h5py.File(path, "r+") as f:
        if how == "config":
            f["config"].attrs["dt"] = 2.0
        elif how == "config_toml":
            f.attrs["config_toml"] = f.attrs["config_toml"].replace("dt = 2.5", "dt = 2.0")
        elif how == "summary":
            f["summary/T_g_mean"][()] = 1.0
        elif how == "no_checkpoint":
            del f["checkpoint"]
        elif how == "no_digest":
            del f.attrs["sha256"]
        elif how == "format_version":
            f.attrs["format_version"] = 99


def make_run_file(kind: str, assets: Path, dest: Path) -> None:
    """``dest`` as one kind of bad run file."""
    good = assets / "good.h5"
    size = good.stat().st_size
    rng = np.random.default_rng(7)
    if kind == "missing":
        return
    if kind == "directory":
        dest.mkdir()
        return
    if kind == "text":
        dest.write_text("this is not a run file\n")
        return
    if kind == "empty":
        dest.write_bytes(b"")
        return
    if kind == "binary":
        dest.write_bytes(rng.integers(0, 256, 5000, dtype=np.uint8).tobytes())
        return
    if kind == "foreign":
        shutil.copy(assets / "foreign.h5", dest)
        return
    shutil.copy(good, dest)
    if kind == "truncated":
        with open(dest, "r+b") as fh:
            fh.truncate(size // 2)
    elif kind.startswith("random4096@"):  # 4096 random bytes at a fraction of the file
        frac = float(kind.split("@")[1])
        corrupt(dest, int(frac * size), rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    elif kind.startswith("flip:"):  # one byte of a dataset's first chunk changed
        off = chunk_offset(dest, kind.split(":", 1)[1]) + 7
        with open(dest, "r+b") as fh:
            fh.seek(off)
            b = fh.read(1)
            fh.seek(off)
            fh.write(bytes([b[0] ^ 0x5A]))
    elif kind.startswith("edit:"):
        _edit(dest, kind.split(":", 1)[1])
    else:  # pragma: no cover
        raise AssertionError(kind)


RUN_FILE_KINDS = [
    "missing", "directory", "text", "empty", "binary", "foreign", "truncated",
    "random4096@0.3", "random4096@0.5", "random4096@0.7", "random4096@0.9",
    "flip:checkpoint/simulation", "flip:timeseries/T_g", "flip:snapshots/x",
    "edit:config", "edit:config_toml", "edit:summary", "edit:no_checkpoint",
    "edit:no_digest", "edit:format_version",
]


# -------------------------------------------------------------- CLI cases ---
# (id, setup(case_dir, assets), argv, words expected in the error line)
def _cfg(text: str):
    def setup(d: Path, a: Path) -> None:
        (d / "bad.toml").write_text(text)
    return setup


def _tiny_cfg(**override):
    def setup(d: Path, a: Path) -> None:
        body = toml(TINY)
        for k, v in override.items():
            # a file gives one of N/tau0 and t_end/orbits (ringplug.config.ALTERNATIVES)
            drop = {k, {"N": "tau0", "t_end": "orbits"}.get(k, k)}
            body = "\n".join(ln for ln in body.splitlines()
                             if not any(ln.startswith(f"{d} =") for d in drop))
            body += f"\n{k} = {v}\n"
        (d / "bad.toml").write_text(body)
    return setup


def _nothing(d: Path, a: Path) -> None:
    pass


def _good_copy(name: str = "run.h5"):
    def setup(d: Path, a: Path) -> None:
        shutil.copy(a / "good.h5", d / name)
        shutil.copy(a / "tiny.toml", d / "tiny.toml")
    return setup


def _run_file(kind: str):
    def setup(d: Path, a: Path) -> None:
        make_run_file(kind, a, d / "run.h5")
        shutil.copy(a / "tiny.toml", d / "tiny.toml")
    return setup


def _words_for(kind: str) -> list[str]:
    return {"missing": ["does not exist"], "directory": ["is a directory"],
            "text": ["not an HDF5 file"], "empty": ["not an HDF5 file"],
            "binary": ["not an HDF5 file"], "foreign": ["not a ringplug run file"],
            "truncated": ["truncated"], "edit:config": ["configuration", "checksum"],
            "edit:config_toml": ["configuration", "checksum"],
            "edit:no_checkpoint": ["checkpoint"], "edit:no_digest": ["checksum"],
            "edit:format_version": ["format_version"],
            }.get(kind, ["damaged"])


BAD_VALUES = [  # key = TOML value, words
    ("dt", "true", "dt must be a real number"), ("N", "true", "N must be an integer"),
    ("seed", "true", "seed must be an integer"), ("eps_n", "true", "eps_n must be a real"),
    ("tau0", "true", "tau0"), ("orbits", "false", "orbits"), ("theta", "true", "theta"),
    ("N", "30.0", "N must be an integer"), ("N", "0", "N must be an integer >= 1"),
    ("N", "-5", "N"), ("seed", "-1", "seed"), ("seed", "2.5", "seed"),
    ("dt", "nan", "dt must be finite"), ("dt", "inf", "dt"), ("dt", "-2.5", "dt"),
    ("dt", '"2.5"', "dt must be a real number"), ("dt", "0", "dt"),
    ("dt", "[2.5]", "dt"), ("dt", "{a = 1}", "dt"),
    ("orbits", "-1", "orbits"), ("eps_n", "1.5", "eps_n"), ("eps_n", "0", "eps_n"),
    ("box", '"T3"', "box"), ("box", "1", "box"), ("gravity", '"magic"', "gravity"),
    ("gravity", "true", "gravity"), ("integrator", '"nope"', "integrator"),
    ("integrator", "3", "integrator"), ("gravity_every", "2.5", "gravity_every"),
    ("gravity_every", "0", "gravity_every"), ("ghost_boxes", "-1", "ghost_boxes"),
    ("ghost_boxes", "true", "ghost_boxes"), ("opening_angle", "true", "opening_angle"),
    ("opening_angle", "3.0", "opening_angle"), ("frequencies", "[1.0, 2.0]", "frequencies"),
    ("frequencies", '"abc"', "frequencies"), ("frequencies", "[true, 1.0, 1.0]", "frequencies"),
    ("frequencies", "[2e-4, nan, 2e-4]", "frequencies"),
    ("scaled_frequencies", "[1.0, 1.0]", "scaled_frequencies"),
    ("v_disp0", "-1.0", "v_disp0"), ("z0", "0", "z0"), ("radius", "1e300", "radius"),
    ("radius", "0", "radius"), ("mass", "-5.68e26", "mass"), ("density", "0", "density"),
    ("r_gc", "1.0", "r"), ("theta", "1e-300", "degenerate"),
    ("particle_density", "true", "density"),
    ("t_contact", "1e-9", "t_contact"), ("t_contact", "true", "t_contact"),
    ("output_every", "-1", "output_every"), ("checkpoint_every", "nan", "checkpoint_every"),
    ("box_x", "75.0", "box_x"),
    ("box_x", "true", "box_x"), ("box_x", "5e6", "root boxes"), ("nonsense", "1", "unknown"),
    ("tau0", "5.0", "fill"), ("N", "100000000", "fill"), ("N", "300000", "fill"),
    ("dt", "1e-300", "CPU years"), ("t_end", "1e300", "t_end"),
    ("gravity_every", "1000000000000", "gravity_every"), ("N", "100000000000000000000", "fill"),
    ("output_every", "1e9", "output_every"), ("dt", "1e6", "longer than the run"),
]

CLI_CASES: list[tuple[str, object, list[str], list[str]]] = []

# -- run: configuration files
CLI_CASES += [
    ("run-config-missing", _nothing, ["run", "nope.toml", "-o", "o.h5"], ["does not exist"]),
    ("run-config-directory", lambda d, a: (d / "c.toml").mkdir(),
     ["run", "c.toml", "-o", "o.h5"], ["is a directory"]),
    ("run-config-binary", lambda d, a: (d / "bad.toml").write_bytes(bytes(range(256)) * 4),
     ["run", "bad.toml", "-o", "o.h5"], ["not UTF-8"]),
    ("run-config-not-toml", _cfg("dt = = 3\n"), ["run", "bad.toml", "-o", "o.h5"],
     ["not valid TOML"]),
    ("run-config-hdf5", lambda d, a: shutil.copy(a / "good.h5", d / "bad.toml"),
     ["run", "bad.toml", "-o", "o.h5"], ["TOML"]),
    ("run-config-key-twice", _cfg("[body]\ntheta = 1.0\n[run]\ntheta = 2.0\n"),
     ["run", "bad.toml", "-o", "o.h5"], ["theta", "twice"]),
    ("run-config-fifo", lambda d, a: os.mkfifo(d / "c.toml"), ["run", "c.toml", "-o", "o.h5"],
     ["not a regular file"]),
    ("run-config-dev-null", _nothing, ["run", "/dev/null", "-o", "o.h5"],
     ["not a regular file"]),
    ("run-output-is-the-config", _good_copy(),
     ["run", "tiny.toml", "-o", "tiny.toml", "--overwrite"], ["configuration file"]),
    ("run-config-nested-table", _cfg("[body]\n[body.inner]\ntheta = 1.0\n"),
     ["run", "bad.toml", "-o", "o.h5"], ["inner"]),
    # one of each pair of alternatives: in a file one would silently replace the other
    ("run-config-t_end-and-orbits", _cfg("[run]\nt_end = 20000.0\norbits = 0.5\n"),
     ["run", "bad.toml", "-o", "o.h5"], ["t_end", "orbits", "both"]),
    ("run-config-N-and-tau0", _cfg("N = 50\ntau0 = 0.1\n"),
     ["run", "bad.toml", "-o", "o.h5"], ["N", "tau0", "both"]),
]
for key, value, words in BAD_VALUES:
    CLI_CASES.append((f"run-{key}={value}", _tiny_cfg(**{key: value}),
                      ["run", "bad.toml", "-o", "o.h5", "--no-progress"], [words]))

CLI_CASES += [
    ("run-gravity_cutoff-beyond-half-box", _tiny_cfg(gravity='"cutoff"', gravity_cutoff="1e6"),
     ["run", "bad.toml", "-o", "o.h5"], ["gravity_cutoff"]),
    ("run-strip-wider-than-box", _tiny_cfg(box='"T2"', box_x="500.0", strip="1e6"),
     ["run", "bad.toml", "-o", "o.h5"], ["strip"]),
]

# -- run: outputs and flags
CLI_CASES += [
    ("run-o-missing-dir", _good_copy(), ["run", "tiny.toml", "-o", "nodir/o.h5"],
     ["does not exist"]),
    ("run-o-directory", lambda d, a: (d / "out").mkdir() or _good_copy()(d, a),
     ["run", "tiny.toml", "-o", "out", "--overwrite"], ["is a directory"]),
    ("run-o-existing", _good_copy(), ["run", "tiny.toml", "-o", "run.h5"], ["exists"]),
    ("run-o-under-a-file", _good_copy(), ["run", "tiny.toml", "-o", "run.h5/x.h5"],
     ["not a directory"]),
    ("run-o-empty", _good_copy(), ["run", "tiny.toml", "-o", ""], ["empty path"]),
    ("run-o-readonly-fs", _good_copy(), ["run", "tiny.toml", "-o", "/proc/o.h5"], ["o.h5"]),
    ("run-resume-and-overwrite", _good_copy(),
     ["run", "tiny.toml", "-o", "run.h5", "--resume", "--overwrite"], ["--resume"]),
    ("run-orbits-negative", _good_copy(), ["run", "tiny.toml", "-o", "o.h5", "--orbits", "-5"],
     ["orbits must be finite and > 0"]),
    ("run-orbits-nan", _good_copy(), ["run", "tiny.toml", "-o", "o.h5", "--orbits", "nan"],
     ["orbits"]),
    ("run-orbits-inf", _good_copy(), ["run", "tiny.toml", "-o", "o.h5", "--orbits", "1e400"],
     ["orbits"]),
    ("run-orbits-word", _good_copy(), ["run", "tiny.toml", "-o", "o.h5", "--orbits", "true"],
     ["orbits must be a number"]),
    ("run-orbits-and-t-end", _good_copy(),
     ["run", "tiny.toml", "-o", "o.h5", "--orbits", "1", "--t-end", "5"], ["not allowed"]),
    ("run-t-end-zero", _good_copy(), ["run", "tiny.toml", "-o", "o.h5", "--t-end", "0"],
     ["t_end"]),
    ("run-unknown-flag", _good_copy(), ["run", "tiny.toml", "--bogus"], ["unrecognized"]),
    ("run-resume-other-config", lambda d, a: (_good_copy()(d, a), _tiny_cfg(dt="2.0")(d, a)),
     ["run", "bad.toml", "-o", "run.h5", "--resume", "--orbits", "1"],
     ["differs", "dt"]),
    ("run-resume-shorter", _good_copy(),
     ["run", "-o", "run.h5", "--resume", "--orbits", "0.25"], ["before its checkpoint"]),
]
# -- every bad run-file kind, to show, plot and run --resume
for kind in RUN_FILE_KINDS:
    w = _words_for(kind)
    CLI_CASES.append((f"show-{kind}", _run_file(kind), ["show", "run.h5"], w))
    CLI_CASES.append((f"plot-{kind}", _run_file(kind), ["plot", "run.h5"], w))
    CLI_CASES.append((f"resume-{kind}", _run_file(kind),
                      ["run", "tiny.toml", "-o", "run.h5", "--resume", "--orbits", "1",
                       "--no-progress"], w))
CLI_CASES += [
    ("plot-prefix-missing-dir", _good_copy(), ["plot", "run.h5", "--prefix", "nodir/p"],
     ["does not exist"]),
    ("plot-prefix-onto-dir", lambda d, a: (_good_copy()(d, a), (d / "p-snapshot.png").mkdir()),
     ["plot", "run.h5", "--prefix", "p"], ["is a directory"]),
]

# -- frequencies
F = ["frequencies", "--mass", "5.68e26", "--density", "687", "--theta", "0.7"]
CLI_CASES += [
    ("freq-mass-negative", _nothing,
     ["frequencies", "--mass", "-5.68e26", "--density", "687", "--theta", "0.7",
      "--radius", "1e8"], ["mass must be finite and > 0"]),
    ("freq-mass-true", _nothing,
     ["frequencies", "--mass", "true", "--density", "687", "--radius", "1e8"],
     ["mass must be a number"]),
    ("freq-mass-nan", _nothing, ["frequencies", "--mass", "nan", "--density", "687",
                                 "--radius", "1e8"], ["mass"]),
    ("freq-density-inf", _nothing, ["frequencies", "--mass", "5.68e26", "--density", "inf",
                                    "--radius", "1e8"], ["density"]),
    ("freq-radius-1e300", _nothing, F + ["--radius", "1e300"], ["r = 1e+300"]),
    ("freq-radius-zero", _nothing, F + ["--radius", "0"], ["r must be finite and > 0"]),
    ("freq-radius-negative", _nothing, F + ["--radius", "-1e8"], ["r must be finite and > 0"]),
    ("freq-radius-inside", _nothing, F + ["--radius", "1e5"], ["a_r"]),
    ("freq-radius-missing", _nothing, F, ["--radius"]),
    ("freq-radius-and-zeta", _nothing, F + ["--radius", "1e8", "--zeta", "3"], ["not allowed"]),
    ("freq-zeta-negative", _nothing, F + ["--zeta", "-3"], ["zeta"]),
    ("freq-theta-range-huge", _nothing,
     ["frequencies", "--mass", "5.68e26", "--density", "687", "--theta-range", "0.4", "5",
      "100000000", "--radius", "1e8"], ["too many"]),
    ("freq-theta-range-word", _nothing,
     F + ["--theta-range", "0.4", "5", "abc", "--radius", "1e8"], ["theta-range"]),
    ("freq-theta-range-one", _nothing,
     F + ["--theta-range", "0.4", "5", "1", "--radius", "1e8"], ["N >= 2"]),
    ("freq-theta-range-negative", _nothing,
     F + ["--theta-range", "-0.4", "5", "10", "--radius", "1e8"], ["theta-range"]),
    ("freq-many-radii-quad", _nothing,
     F + ["--theta-range", "0.4", "5", "5000", "--method", "quad", "--radius", "1e8", "2e8",
          "3e8"], ["rows"]),
    ("freq-plot-missing-dir", _nothing, F + ["--radius", "1e8", "--plot", "nodir/f.png"],
     ["does not exist"]),
    ("freq-plot-directory", lambda d, a: (d / "f.png").mkdir(),
     F + ["--radius", "1e8", "--plot", "f.png"], ["is a directory"]),
    ("freq-plot-bad-format", _nothing, F + ["--radius", "1e8", "--plot", "f.xyz"],
     ["extension"]),
    ("freq-method-bad", _nothing, F + ["--radius", "1e8", "--method", "magic"], ["method"]),
    ("freq-theta-zero", _nothing, ["frequencies", "--mass", "5.68e26", "--density", "687",
                                   "--theta", "0", "--radius", "1e8"], ["theta"]),
    ("freq-body-unknown", _nothing, ["frequencies", "--body", "nope", "--radius", "1e8"],
     ["invalid choice"]),
    ("freq-body-and-theta", _nothing, ["frequencies", "--body", "saturn", "--theta", "0.7",
                                       "--radius", "1e8"], ["--theta"]),
    ("freq-particle-density-zero", _nothing, F + ["--radius", "1e8", "--particle-density", "0"],
     ["particle_density"]),
    ("freq-no-body", _nothing, ["frequencies", "--radius", "1e8"], ["mass"]),
]

# -- sweep
CLI_CASES += [
    ("sweep-missing", _nothing, ["sweep", "nope.toml"], ["does not exist"]),
    ("sweep-directory", lambda d, a: (d / "s.toml").mkdir(), ["sweep", "s.toml"],
     ["is a directory"]),
    ("sweep-not-toml", _cfg("[grid\n"), ["sweep", "bad.toml"], ["not valid TOML"]),
    ("sweep-unknown-key", _cfg("oops = 1\n"), ["sweep", "bad.toml"], ["oops"]),
    ("sweep-grid-not-list", _cfg("[grid]\ntheta = 1.0\n"), ["sweep", "bad.toml"],
     ["non-empty list"]),
    ("sweep-grid-empty-list", _cfg("[grid]\ntheta = []\n"), ["sweep", "bad.toml"],
     ["non-empty list"]),
    ("sweep-key-in-base-and-grid", _cfg("[base]\ntheta = 1.0\n[grid]\ntheta = [0.5, 2.0]\n"),
     ["sweep", "bad.toml"], ["theta", "[base] and [grid]"]),
    ("sweep-t_end-and-orbits", _cfg("[base]\nt_end = 2e4\n[grid]\norbits = [0.5, 1.0]\n"),
     ["sweep", "bad.toml"], ["t_end", "orbits"]),
    ("sweep-grid-bool", _cfg("[grid]\ndt = [2.5, true]\n"), ["sweep", "bad.toml"],
     ["dt must be a real number"]),
    ("sweep-grid-unknown", _cfg("[grid]\nnot_a_key = [1, 2]\n"), ["sweep", "bad.toml"],
     ["not_a_key"]),
    ("sweep-base-bad", _cfg("[base]\nN = true\n"), ["sweep", "bad.toml"], ["N must be"]),
    ("sweep-base-not-table", _cfg("base = 3\n"), ["sweep", "bad.toml"], ["base"]),
    ("sweep-retries-bool", _cfg("retries = true\n"), ["sweep", "bad.toml"], ["retries"]),
    ("sweep-retries-negative", _cfg("retries = -1\n"), ["sweep", "bad.toml"], ["retries"]),
    ("sweep-output-dir-number", _cfg("output_dir = 5\n"), ["sweep", "bad.toml"],
     ["output_dir"]),
    ("sweep-output-dir-is-file", lambda d, a: (_cfg('output_dir = "f"\n')(d, a),
                                               (d / "f").write_text("x")),
     ["sweep", "bad.toml"], ["not a directory"]),
    ("sweep-output-dir-readonly", _cfg('output_dir = "/proc/ringplug-sweep"\n'),
     ["sweep", "bad.toml"], ["output_dir"]),
    ("sweep-grid-too-large", _cfg("[grid]\n" + "\n".join(
        f"{k} = [{', '.join(str(1.0 + i / 100) for i in range(20))}]"
        for k in ("theta", "dt", "eps_n", "tau0")) + "\n"), ["sweep", "bad.toml"], ["at most"]),
    ("sweep-workers-zero", _cfg("[grid]\ntheta = [1.0]\n"),
     ["sweep", "bad.toml", "--workers", "0"], ["--workers"]),
    ("sweep-workers-word", _cfg("[grid]\ntheta = [1.0]\n"),
     ["sweep", "bad.toml", "--workers", "two"], ["--workers"]),
    ("sweep-workers-thousands", _cfg("[grid]\ntheta = [1.0]\n"),
     ["sweep", "bad.toml", "--workers", "5000"], ["--workers"]),
    ("sweep-scheduler-garbage", _cfg("[grid]\ntheta = [1.0]\n"),
     ["sweep", "bad.toml", "--scheduler", "garbage"], ["address"]),
    ("sweep-workers-negative", _cfg("[grid]\ntheta = [1.0]\n"),
     ["sweep", "bad.toml", "--workers", "-1"], ["--workers"]),
]

# -- crosscheck
CLI_CASES += [
    ("crosscheck-config-missing", _nothing, ["crosscheck", "nope.toml"], ["does not exist"]),
    ("crosscheck-seeds-zero", _good_copy(), ["crosscheck", "tiny.toml", "--seeds", "0"],
     ["--seeds"]),
    ("crosscheck-seeds-word", _good_copy(), ["crosscheck", "tiny.toml", "--seeds", "true"],
     ["--seeds"]),
    ("crosscheck-workers-zero", _good_copy(), ["crosscheck", "tiny.toml", "--workers", "0"],
     ["--workers"]),
    ("crosscheck-t-start", _good_copy(), ["crosscheck", "tiny.toml", "--t-start", "2"],
     ["--t-start"]),
    ("crosscheck-threshold", _good_copy(),
     ["crosscheck", "tiny.toml", "--impact-threshold", "-1"], ["--impact-threshold"]),
    ("crosscheck-o-missing-parent", _good_copy(), ["crosscheck", "tiny.toml", "-o", "no/dir"],
     ["does not exist"]),
    ("crosscheck-config-bool", _tiny_cfg(dt="true"), ["crosscheck", "bad.toml"], ["dt"]),
]

# -- the command line itself
CLI_CASES += [
    ("no-command", _nothing, [], ["command"]),
    ("unknown-command", _nothing, ["fly"], ["invalid choice"]),
    ("unknown-top-flag", _nothing, ["--bogus"], ["unrecognized"]),
    ("show-no-file", _nothing, ["show"], ["required"]),
]


# One Python process runs every CLI case through ringplug.cli.main, each in its own
# directory with file descriptors 1 and 2 redirected to files (so output of C code and
# of HDF5 is caught too): starting an interpreter per case (~1 s with REBOUND, h5py
# and numpy imported) would make 200 cases take minutes.  test_cli_cases_in_fresh_
# processes runs a sample of them through real `python -m ringplug.cli` processes.
_BATCH = r"""
import json, os, sys
import ringplug.cli as cli
cases = json.load(open(sys.argv[1]))
out = {}
for name, d, argv in cases:
    os.chdir(d)
    fo, fe = open("../" + name + ".out", "w"), open("../" + name + ".err", "w")
    saved = os.dup(1), os.dup(2)
    sys.stdout.flush(); sys.stderr.flush()
    os.dup2(fo.fileno(), 1); os.dup2(fe.fileno(), 2)
    try:
        rc = cli.main(argv)
    except SystemExit as e:
        rc = e.code if isinstance(e.code, int) else 1
    except BaseException as e:
        import traceback; traceback.print_exc(); rc = "escaped " + type(e).__name__
    sys.stdout.flush(); sys.stderr.flush()
    os.dup2(saved[0], 1); os.dup2(saved[1], 2)
    os.close(saved[0]); os.close(saved[1]); fo.close(); fe.close()
    cli._STDOUT_CLOSED = False
    out[name] = rc
json.dump(out, open(sys.argv[2], "w"))
"""


def _case_dir(base: Path, name: str) -> Path:
    return base / name.replace("/", "_").replace(" ", "_")


@pytest.fixture(scope="module")
def cli_results(assets, tmp_path_factory) -> dict[str, dict]:
    import json

    base = tmp_path_factory.mktemp("cli")
    cases, before = [], {}
    for name, setup, argv, _ in CLI_CASES:
        d = _case_dir(base, name)
        d.mkdir()
        setup(d, assets)
        before[name] = state(d)
        cases.append((d.name, str(d), argv))
    (base / "cases.json").write_text(json.dumps(cases))
    r = subprocess.run([sys.executable, "-c", _BATCH, str(base / "cases.json"),
                        str(base / "rc.json")], capture_output=True, text=True, timeout=900,
                       env={**os.environ, "PYTHONWARNINGS": "default"})
    assert r.returncode == 0, r.stderr
    rcs = json.loads((base / "rc.json").read_text())
    results = {}
    for name, _, _, _ in CLI_CASES:
        d = _case_dir(base, name)
        results[name] = {"rc": rcs[d.name], "stderr": (base / f"{d.name}.err").read_text(),
                         "stdout": (base / f"{d.name}.out").read_text(),
                         "before": before[name], "after": state(d)}
    return results


def _check_cli_result(name: str, words: list[str], r: dict) -> None:
    assert isinstance(r["rc"], int) and r["rc"] != 0, \
        f"exit status {r['rc']!r} for {name}: {r['stdout'][-300:]} {r['stderr'][-2000:]}"
    line = one_error_line(r["stderr"])
    for w in words:
        assert w.lower() in line.lower(), f"{w!r} not in {line!r}"
    assert r["after"] == r["before"], "files were created or changed"


@pytest.mark.parametrize("case", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input_is_one_line_and_changes_nothing(case, cli_results) -> None:
    _check_cli_result(case[0], case[3], cli_results[case[0]])


# Cases again, each in a fresh `python -m ringplug.cli` process (~2 s each on a loaded
# machine): a few by default, one of each kind in the slow set.
FRESH = ["run-dt=true", "resume-random4096@0.5", "freq-mass-negative", "no-command"]
FRESH_SLOW = ["run-config-missing", "run-N=100000000", "run-o-missing-dir",
              "run-o-directory", "show-truncated", "plot-text", "freq-radius-1e300",
              "freq-theta-range-huge", "sweep-output-dir-readonly", "run-resume-other-config",
              "sweep-grid-bool", "plot-edit:config"]


@pytest.mark.parametrize("names", [
    pytest.param(FRESH, id="sample"), pytest.param(FRESH_SLOW, id="all-kinds",
                                                   marks=pytest.mark.slow)])
def test_cli_cases_in_fresh_processes(names, assets, tmp_path) -> None:
    by_name = {c[0]: c for c in CLI_CASES}

    def one(name: str) -> tuple[str, dict]:
        _, setup, argv, _ = by_name[name]
        d = _case_dir(tmp_path, name)
        d.mkdir()
        setup(d, assets)
        before = state(d)
        p = subprocess.run(PY + argv, cwd=d, capture_output=True, text=True, timeout=300)
        return name, {"rc": p.returncode, "stderr": p.stderr, "stdout": p.stdout,
                      "before": before, "after": state(d)}

    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        for name, r in pool.map(one, names):
            _check_cli_result(name, by_name[name][3], r)


# -------------------------------------------------------------- API cases ---
def _sim_with_hill() -> rebound.Simulation:
    sim = rebound.Simulation()
    sim.G = scipy.constants.G
    sim.gravity = "none"
    sim.root_size = 100.0
    sim.boundary = "shear"
    sim.add(m=1e3, r=1.0, x=1.0)
    sim.add(m=1e3, r=1.0, x=5.0)
    ringplug.attach(sim, ringplug.Frequencies.keplerian(2e-4))
    return sim


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _resume_kind(kind: str):
    def call(tmp: Path, assets: Path) -> None:
        make_run_file(kind, assets, tmp / "run.h5")
        Patch.resume(tmp / "run.h5")
    return call


API_CASES = [  # (id, call(tmp, assets), exception, words)
    ("config-dt-true", lambda t, a: PatchConfig(dt=True), TypeError, "dt"),
    ("config-N-true", lambda t, a: PatchConfig(N=True), TypeError, "N"),
    ("config-N-float", lambda t, a: PatchConfig(N=30.0), TypeError, "N"),
    ("config-N-npfloat", lambda t, a: PatchConfig(N=np.float64(30)), TypeError, "N"),
    ("config-N-npbool", lambda t, a: PatchConfig(N=np.bool_(True)), TypeError, "N"),
    ("config-seed-true", lambda t, a: PatchConfig(seed=True), TypeError, "seed"),
    ("config-eps-true", lambda t, a: PatchConfig(eps_n=True), TypeError, "eps_n"),
    ("config-dt-str", lambda t, a: PatchConfig(dt="2.5"), TypeError, "dt"),
    ("config-dt-nan", lambda t, a: PatchConfig(dt=math.nan), ValueError, "dt"),
    ("config-freq-str", lambda t, a: PatchConfig(frequencies="abc"), ValueError, "frequencies"),
    ("config-unknown", lambda t, a: config_from_mapping({"nonsense": 1}), ValueError, "unknown"),
    ("config-not-mapping", lambda t, a: config_from_mapping([1, 2]), TypeError, "mapping"),
    ("patch-config-str", lambda t, a: Patch("theta2.toml"), TypeError, "config"),
    ("patch-N-too-many", lambda t, a: Patch(N=300000), ValueError, "fill"),
    ("patch-N-1e8", lambda t, a: Patch(N=100_000_000, box_x=1e6, box_y=1e6), ValueError,
     "memory"),
    ("patch-strip-beyond-box", lambda t, a: Patch(box="T2", strip=1e5, N=10), ValueError,
     "strip"),
    ("load-config-missing", lambda t, a: load_config(t / "nope.toml"), FileNotFoundError,
     "does not exist"),
    ("load-config-dir", lambda t, a: load_config(t), IsADirectoryError, "directory"),
    ("load-config-binary", lambda t, a: load_config(_write(t / "b.toml", b"\xff\xfe\x00")),
     ValueError, "UTF-8"),
    ("run-output-missing-dir", lambda t, a: Patch(**TINY).run(t / "no" / "o.h5"),
     FileNotFoundError, "does not exist"),
    ("run-output-dir", lambda t, a: Patch(**TINY).run(t, overwrite=True), IsADirectoryError,
     "directory"),
    ("run-output-exists", lambda t, a: Patch(**TINY).run(shutil.copy(a / "good.h5", t / "o.h5")),
     FileExistsError, "exists"),
    ("resume-orbits-true", lambda t, a: Patch.resume(a / "good.h5", orbits=True), TypeError,
     "orbits"),
    ("resume-orbits-negative", lambda t, a: Patch.resume(a / "good.h5", orbits=-1.0),
     ValueError, "orbits"),
    ("resume-shorter", lambda t, a: Patch.resume(a / "good.h5", orbits=0.1), ValueError,
     "checkpoint"),
    ("resume-other-config", lambda t, a: Patch.resume(
        a / "good.h5", config=PatchConfig(**{**TINY, "eps_n": 0.5})), ValueError, "eps_n"),
    ("resume-config-not-config", lambda t, a: Patch.resume(a / "good.h5", config={"dt": 1}),
     TypeError, "config"),
    ("add-contacts-eps-true", lambda t, a: ringplug.add_contacts(_sim_with_hill(), True),
     TypeError, "eps_n"),
    ("add-contacts-eps-str", lambda t, a: ringplug.add_contacts(_sim_with_hill(), "0.5"),
     TypeError, "eps_n"),
    ("attach-not-frequencies", lambda t, a: ringplug.attach(rebound.Simulation(), "abc"),
     TypeError, "Frequencies"),
    ("gravity-every-true", lambda t, a: ringplug.add_self_gravity(_sim_with_hill(), "basic",
                                                                 every=True), ValueError, "every"),
    ("gravity-opening-true", lambda t, a: ringplug.add_self_gravity(
        _sim_with_hill(), "tree", opening_angle=True), TypeError, "opening_angle"),
    ("gravity-ghost-true", lambda t, a: ringplug.add_self_gravity(
        _sim_with_hill(), "basic", ghost_boxes=(True, 1)), TypeError, "ghost_boxes"),
    ("sweep-retries-true", lambda t, a: sweep.SweepSpec(retries=True), TypeError,
     "retries"),
    ("sweep-grid-bool", lambda t, a: sweep.SweepSpec(grid={"N": [True]}), TypeError,
     "N"),
    ("sweep-load-missing", lambda t, a: sweep.load_sweep(t / "s.toml"),
     FileNotFoundError, "does not exist"),
    ("sweep-workers-zero", lambda t, a: sweep.run_sweep(
        sweep.SweepSpec(output_dir=str(t / "s")), n_workers=0), ValueError,
     "n_workers"),
    ("read-run-dir", lambda t, a: io.read_run(t), IsADirectoryError, "directory"),
] + [(f"resume-{k}", _resume_kind(k),
      FileNotFoundError if k == "missing" else IsADirectoryError if k == "directory"
      else io.RunFileError, _words_for(k)[0]) for k in RUN_FILE_KINDS]


@pytest.mark.parametrize("case", API_CASES, ids=[c[0] for c in API_CASES])
def test_api_bad_input_raises_the_documented_exception(case, tmp_path, assets) -> None:
    name, call, exc, words = case
    work = tmp_path / "w"
    work.mkdir()
    before = state(assets)
    with pytest.raises(exc) as info:
        call(work, assets)
    msg = str(info.value)
    assert "\n" not in msg and words.lower() in msg.lower(), msg
    assert state(assets) == before


def test_random_damage_is_refused_or_touches_no_content(assets, tmp_path) -> None:
    """Bytes overwritten anywhere: the file is refused, or the bytes were unused (HDF5
    leaves zero-filled slack in its metadata blocks) and every value reads back as
    written.  Never silently different numbers."""
    good = io.read_run(assets / "good.h5")
    size = (assets / "good.h5").stat().st_size
    rng = np.random.default_rng(2026)
    refused = 0
    for _ in range(40):
        bad = tmp_path / "bad.h5"
        shutil.copy(assets / "good.h5", bad)
        n = int(rng.choice([1, 16, 4096]))
        corrupt(bad, int(rng.integers(0, size - n)),
                rng.integers(0, 256, n, dtype=np.uint8).tobytes())
        try:
            rec = io.read_run(bad)
        except io.RunFileError:
            refused += 1
            continue
        assert repr(rec.config) == repr(good.config)  # repr: NaN == NaN
        assert repr(rec.summary) == repr(good.summary)
        for part in ("timeseries", "snapshots", "checkpoint"):
            a, b = getattr(good, part), getattr(rec, part)
            assert a.keys() == b.keys()
            assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a), part
    assert refused >= 10  # most damage hits content (measured: about half of 60 trials)


def test_numpy_scalars_are_accepted_where_python_numbers_are() -> None:
    c = PatchConfig(N=np.int64(30), seed=np.int32(3), dt=np.float32(2.5), eps_n=np.float64(0.5),
                    gravity_every=np.int16(10), frequencies=np.array([2e-4, 1.9e-4, 2.1e-4]))
    assert (type(c.N), type(c.seed), type(c.dt)) == (int, int, float)
    assert c.N == 30 and c.seed == 3 and c.dt == 2.5 and c.frequencies == [2e-4, 1.9e-4, 2.1e-4]
    assert config_from_mapping(c.to_dict()) == c  # the normalised values round-trip


# ------------------------------------------------------------------ faults ---
def _same_run(a: Path, b: Path) -> None:
    ra, rb = io.read_run(a), io.read_run(b)
    assert ra.attrs["complete"] == rb.attrs["complete"] == 1
    assert set(ra.timeseries) == set(rb.timeseries)
    for k in ra.timeseries:
        assert np.array_equal(ra.timeseries[k], rb.timeseries[k], equal_nan=True), k
    for q in ("t", "x", "y", "z", "vx", "vy", "vz"):
        assert np.array_equal(ra.snapshots[q], rb.snapshots[q]), q
    # The checkpoints' REBOUND binaries differ in walltime; their states must not.
    sa, sb = Patch.resume(a).sim, Patch.resume(b).sim
    assert (sa.t, sa.steps_done, sa.N) == (sb.t, sb.steps_done, sb.N)
    for q in ("xyz", "vxvyvz"):
        xa, xb = np.empty((sa.N, 3)), np.empty((sb.N, 3))
        sa.serialize_particle_data(**{q: xa})
        sb.serialize_particle_data(**{q: xb})
        assert np.array_equal(xa, xb), q


LONG = {**TINY, "orbits": 30.0, "output_every": 4034.0, "checkpoint_every": 8068.0,
        "snapshot_every": 32270.0}


def _start(cfg: Path, out: Path, *extra: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(PY + ["run", str(cfg), "-o", str(out), "--no-progress", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.time() + timeout
    while not path.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert path.exists(), proc.communicate()[1]


def _resume_to_end_and_compare(out: Path, tmp: Path, cfg: dict) -> None:
    """Resume ``out`` to the end of the next whole orbit after its checkpoint through the
    CLI, and compare with an uninterrupted run of that length."""
    rec = io.read_run(out)
    assert rec.attrs["complete"] == 0
    p = Patch.resume(out)
    orbits = math.floor(p.sim.t / p.period) + 1.0
    r = subprocess.run(PY + ["run", "-o", str(out), "--resume", "--orbits", str(orbits),
                             "--no-progress"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    ref = tmp / "reference.h5"
    Patch(**{**cfg, "orbits": orbits}, progress=False).run(ref, progress=False)
    _same_run(out, ref)


def test_sigterm_saves_a_checkpoint_that_resumes_bit_identically(tmp_path) -> None:
    cfg = tmp_path / "long.toml"
    cfg.write_text(toml(LONG))
    out = tmp_path / "run.h5"
    proc = _start(cfg, out)
    try:
        _wait_for(out, proc)
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "SIGTERM" in one_error_line(err) and "--resume" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.toml", "run.h5"]
    _resume_to_end_and_compare(out, tmp_path, LONG)


def _limit_file_size(nbytes: int):
    def pre() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a kill
    return pre


def test_full_disk_stops_with_one_line_and_keeps_the_last_checkpoint(tmp_path) -> None:
    # RLIMIT_FSIZE makes every write beyond the limit fail with EFBIG, as a full disk
    # fails with ENOSPC: the limit lies between the first and the final file size.
    cfg = {**LONG, "orbits": 2.0}
    ref = tmp_path / "ref.h5"
    Patch(**cfg, progress=False).run(ref, progress=False)
    first = tmp_path / "first.h5"
    Patch(**{**cfg, "orbits": 0.125}, progress=False).run(first, progress=False)
    limit = (first.stat().st_size + ref.stat().st_size) // 2
    (tmp_path / "c.toml").write_text(toml(cfg))
    out = tmp_path / "run.h5"
    proc = _start(tmp_path / "c.toml", out, preexec_fn=_limit_file_size(limit))
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err
    line = one_error_line(err)
    # HDF5 reports the EFBIG of the write as "File write failed": the errno is lost
    assert "cannot write the checkpoint" in line and "intact" in line, line
    assert not (tmp_path / "run.h5.tmp").exists() and not (tmp_path / "run.h5.lock").exists()
    _resume_to_end_and_compare(out, tmp_path, cfg)


def _tmpfs(path: Path, size: str) -> bool:
    path.mkdir()
    if os.geteuid() != 0:
        return False
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                       capture_output=True)
    return r.returncode == 0


def test_real_full_filesystem_mid_run(tmp_path) -> None:
    """A small tmpfs that fills up while the run writes (ENOSPC; needs root and mount,
    skipped otherwise)."""
    cfg = {**LONG, "orbits": 2.0}
    mnt = tmp_path / "mnt"
    if not _tmpfs(mnt, "600k"):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        (tmp_path / "c.toml").write_text(toml(cfg))
        out = mnt / "run.h5"
        ref = tmp_path / "ref.h5"
        Patch(**cfg, progress=False).run(ref, progress=False)
        # room for the first saves, not for the last (a save needs the old file and
        # its replacement side by side)
        (mnt / "filler").write_bytes(b"\0" * (600 * 1024 - int(1.5 * ref.stat().st_size)))
        proc = _start(tmp_path / "c.toml", out)
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 1, err
        line = one_error_line(err)
        assert "cannot write the checkpoint" in line and "intact" in line, line
        saved = tmp_path / "saved.h5"
        shutil.copy(out, saved)
        assert sorted(p.name for p in mnt.iterdir()) == ["filler", "run.h5"]
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)
    _resume_to_end_and_compare(saved, tmp_path, cfg)


def test_second_writer_is_refused_in_one_line_and_the_first_is_unharmed(tmp_path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml({**LONG, "orbits": 200.0}))
    out = tmp_path / "run.h5"
    first = _start(cfg, out)
    try:
        _wait_for(out, first)
        second = subprocess.run(PY + ["run", str(cfg), "-o", str(out), "--overwrite",
                                      "--no-progress"], capture_output=True, text=True,
                                timeout=120)
        third = subprocess.run(PY + ["run", "-o", str(out), "--resume", "--no-progress"],
                               capture_output=True, text=True, timeout=120)
        assert first.poll() is None, "the first run ended before the others were tried"
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=120)
    finally:
        first.kill()
    for other in (second, third):
        assert other.returncode == 1, other.stderr
        assert "being written by another process" in one_error_line(other.stderr)
    assert first.returncode == 128 + signal.SIGTERM, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml", "run.h5"]
    p = Patch.resume(out)  # the first writer's file is whole and resumable
    assert p.sim.t > 0 and io.read_run(out).attrs["complete"] == 0


def test_writer_lock_is_reentrant_and_released(tmp_path) -> None:
    path = tmp_path / "never-written.h5"
    with io.writer_lock(path), io.writer_lock(path):
        assert os.path.exists(str(path) + ".lock")
    assert not os.path.exists(str(path) + ".lock")


def test_closed_stdout_is_no_traceback_and_the_run_completes(tmp_path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml(TINY))
    out = tmp_path / "run.h5"
    r = subprocess.run(" ".join(PY) + f" run {cfg} -o {out} --no-progress | head -1",
                       shell=True, capture_output=True, text=True, timeout=300,
                       executable="/bin/bash")
    assert r.stdout.startswith("ringplug run: N = 80")
    assert r.stderr == "", r.stderr
    assert io.read_run(out).attrs["complete"] == 1
    # More than a pipe buffer (64 KiB) of table, so the write does hit the closed pipe:
    # ringplug's own status is then 141 (128 + SIGPIPE), like any Unix tool's.
    r = subprocess.run(" ".join(PY) + " frequencies --mass 5.68e26 --density 687 "
                       "--theta-range 0.4 5 5000 --radius 1e8 | head -1; "
                       "exit ${PIPESTATUS[0]}", shell=True, capture_output=True, text=True,
                       timeout=120, executable="/bin/bash")
    assert r.returncode == 141 and r.stderr == "", r.stderr


def test_stdout_on_a_full_device_is_one_line(assets) -> None:
    with open("/dev/full", "w") as full:
        r = subprocess.run(PY + ["show", str(assets / "good.h5")], stdout=full,
                           stderr=subprocess.PIPE, text=True, timeout=120)
    assert r.returncode == 1
    assert "standard output" in one_error_line(r.stderr)


def test_failed_run_makes_the_sweep_exit_non_zero(tmp_path) -> None:
    pytest.importorskip("dask.distributed")
    s = tmp_path / "s.toml"
    base = "\n".join(f"{k} = {v!r}" for k, v in TINY.items())
    # t_contact = 2 s with dt = 2.5 s is refused when the run starts (< 1 step a contact)
    s.write_text(f'output_dir = "out"\nretries = 0\n[base]\n{base}\n'
                 "[grid]\nt_contact = [2.0, 20.0]\n")
    r = subprocess.run(PY + ["sweep", str(s), "--workers", "1", "--no-progress"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert "1 of 2 runs failed" in r.stderr


def test_uninterrupted_extension_through_resume_is_bit_identical(tmp_path, assets) -> None:
    """What resume may change, the run length: a complete 1/2-orbit run extended to 1
    orbit equals a 1-orbit run."""
    out = tmp_path / "run.h5"
    shutil.copy(assets / "good.h5", out)
    r = subprocess.run(PY + ["run", str(assets / "tiny.toml"), "-o", str(out), "--resume",
                             "--orbits", "1", "--no-progress"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    ref = tmp_path / "ref.h5"
    Patch(**{**TINY, "orbits": 1.0}, progress=False).run(ref, progress=False)
    _same_run(out, ref)


def test_resuming_a_complete_run_changes_nothing(tmp_path, assets) -> None:
    out = tmp_path / "run.h5"
    shutil.copy(assets / "good.h5", out)
    before = state(tmp_path)
    r = subprocess.run(PY + ["run", "-o", str(out), "--resume", "--no-progress"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "is complete" in r.stdout
    assert state(tmp_path) == before


def test_a_large_run_warns_with_numbers() -> None:
    # 4e4 particles for 1e4 orbits: ~1.3e8 steps, estimated above a CPU day
    with pytest.warns(ringplug.patch.SizeWarning, match="CPU hours"):
        p = Patch(N=40_000, box_x=2000.0, box_y=2000.0, orbits=1e4, progress=False)
    assert p.estimate["cpu_seconds"] > 86400


def test_placing_particles_is_fast_and_never_overlaps() -> None:
    """The cell grid places 3e5 spheres in a 3000 x 3000 m T1-like box in seconds
    (CPU time; the pairwise-rejection version took minutes)."""
    from scipy.spatial import cKDTree

    from ringplug.patch import random_positions

    rng = np.random.default_rng(3)
    t0 = time.process_time()
    p = random_positions(300_000, 1.0, 3000.0, 3000.0, 3000.0, 5.0, rng)
    cpu = time.process_time() - t0
    assert cpu < 10.0, cpu  # ~1 s measured; 10 s leaves room for a loaded machine
    w = np.column_stack([p[:, 0] % 3000.0, p[:, 1] % 3000.0, p[:, 2] + 50.0])
    assert not cKDTree(w, boxsize=(3000.0, 3000.0, 1e3)).query_pairs(2.0)
    assert np.abs(p[:, 2]).max() <= 5.0 and np.abs(p[:, :2]).max() <= 1500.0
