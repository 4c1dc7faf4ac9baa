"""ringplug alone on sg.toml (seed 1) with self-gravity refreshed every argv[1] steps,
against both codes' seed 1 in sg-crosscheck/crosscheck.h5 (written by
``ringplug crosscheck sg.toml --seeds 2``), over the same averaging window.

Usage, in a directory holding sg.toml and sg-crosscheck/:  python sg_gravity_every.py 1
"""

import sys

import h5py
import numpy as np

from ringplug.crosscheck import _window_mean, run_code
from ringplug.patch import load_config

every = int(sys.argv[1])
cfg = {k: v for k, v in load_config("sg.toml").to_dict().items() if v is not None}
cfg.update(gravity_every=every, seed=1)
r = run_code(cfg, "ringplug")
s = r["series"]
t = np.asarray(s["t"])
t0 = 195000.0  # the cross-check's window: the second half of the 12 orbits
with h5py.File("sg-crosscheck/crosscheck.h5") as f:
    for q in ("c_x_box", "c_z_box", "t_v", "omega_c"):
        a = _window_mean(t, np.asarray(s[q]), t0)
        out = [f"{q}: ringplug every={every} {a[0]:.5g}+-{a[1]:.2g}"]
        for code in ("ringplug", "rebound"):
            g = f[f"{code}/seed1"]
            b = _window_mean(g["t"][()], g[q][()], t0)
            out.append(f"{code} (crosscheck, ringplug every=50) {b[0]:.5g}+-{b[1]:.2g}")
        print("  ".join(out), flush=True)
print("cpu", r["cpu_s"])
