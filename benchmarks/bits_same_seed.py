"""Same seed, same bits: dump a few short fixed-seed runs, or compare two dumps.

Run it with the ringplug to test and with a reference one (another checkout and
venv), then compare::

    python benchmarks/bits_same_seed.py dump new.npz      # with this ringplug
    /ref/.venv/bin/python benchmarks/bits_same_seed.py dump old.npz
    python benchmarks/bits_same_seed.py compare old.npz new.npz

Each scene is run through ``Patch.run`` with an output file; the dump holds its
final particles (positions, velocities, as float64 bits), every time series and the
snapshot positions, read back from the run file.  ``compare`` reports every array
that differs in a single bit (NaN equal to NaN) and exits 1 if any does.
"""

from __future__ import annotations

import os
import sys
import tempfile

import numpy as np

SMALL = {"box_x": 100.0, "box_y": 100.0, "tau0": 0.2, "orbits": 2.0, "output_every": 8067.5,
         "checkpoint_every": 16135.0, "snapshot_every": 16135.0, "seed": 5}
SCENES = {
    "t1": SMALL,
    "t1_force": {**SMALL, "contact_scheme": "force", "seed": 7},
    "t2_cutoff": {**SMALL, "box": "T2", "box_x": 400.0, "box_y": 100.0, "strip": 100.0,
                  "gravity": "cutoff", "gravity_cutoff": 40.0, "gravity_every": 10,
                  "orbits": 1.0, "seed": 11},
    "t1_tree": {**SMALL, "gravity": "tree", "gravity_every": 10, "orbits": 1.0, "seed": 3},
    "t1_rk4": {**SMALL, "integrator": "rk4", "orbits": 0.5, "seed": 9},
}


def dump(path: str) -> None:
    from ringplug import io
    from ringplug.patch import Patch

    out: dict[str, np.ndarray] = {}
    with tempfile.TemporaryDirectory() as d:
        for name, cfg in SCENES.items():
            p = Patch(progress=False, **cfg)
            f = os.path.join(d, name + ".h5")
            p.run(f, progress=False)
            xyz, v = np.empty((p.sim.N, 3)), np.empty((p.sim.N, 3))
            p.sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
            out[f"{name}/xyz"], out[f"{name}/vxvyvz"] = xyz, v
            rec = io.read_run(f)
            for k, a in rec.timeseries.items():
                out[f"{name}/ts/{k}"] = np.asarray(a)
            for k in ("t", "x", "y", "z", "vx", "vy", "vz"):
                out[f"{name}/snap/{k}"] = np.asarray(rec.snapshots[k])
    np.savez(path, **out)
    print(f"{path}: {len(out)} arrays from {len(SCENES)} scenes")


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    differ = []
    for k in sorted(set(a.files) | set(b.files)):
        if k not in a.files or k not in b.files:
            print(f"only in {'B' if k in b.files else 'A'}: {k}")
            continue
        x, y = a[k], b[k]
        same = x.shape == y.shape and x.dtype == y.dtype and (
            x.tobytes() == y.tobytes() or np.array_equal(x, y, equal_nan=True))
        if not same:
            differ.append(k)
    common = len(set(a.files) & set(b.files))
    print(f"{common} arrays in both, {len(differ)} differ"
          + (": " + ", ".join(differ) if differ else " (bit for bit)"))
    return 1 if differ else 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "dump":
        dump(sys.argv[2])
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    else:
        sys.exit(__doc__)
