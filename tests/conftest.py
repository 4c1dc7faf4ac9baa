"""Make the tests, and every Python process they start, import the installed ringplug.

``python -m pytest`` from the repository root puts the root on ``sys.path``, where
the bare ``ringplug/`` source tree lies.  After a regular (non-editable) install that
tree holds no compiled ``_libringplug``, so it is taken off the path and the installed
package is used; after an editable install (library built in place) it is the
package.  Subprocesses that tests start (``python -c``, the CLI, Dask workers) put
their working directory first on their path: the tests therefore run in a scratch
directory outside the repository, which also keeps files a test writes by relative
name out of the source tree.  ringplug is imported here, before any test module
imports ``reboundx``: ringplug's library makes ``libreboundx`` loadable wherever the
venv lives.
"""

import atexit
import glob
import os
import shutil
import sys
import tempfile

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_SOURCE_PACKAGE = os.path.join(_ROOT, "ringplug")

if not glob.glob(os.path.join(_SOURCE_PACKAGE, "_libringplug*.so")):
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _ROOT]

import ringplug  # noqa: E402,F401

_SCRATCH = tempfile.mkdtemp(prefix="ringplug-tests-")
atexit.register(shutil.rmtree, _SCRATCH, ignore_errors=True)


def pytest_sessionstart(session) -> None:
    # After pytest has resolved its test paths (relative to the repository root), before
    # any test runs.
    os.chdir(_SCRATCH)


def full_and_resumed(tmp_path, config: dict):
    """Run files of ``config`` run straight through and run to half its orbits, then
    resumed to the full length (`ringplug.io.read_run` of each)."""
    from ringplug import Patch, io

    full = tmp_path / "full.h5"
    Patch(**config).run(full, progress=False)
    part = tmp_path / "part.h5"
    Patch(**{**config, "orbits": config["orbits"] / 2}).run(part, progress=False)
    resumed = Patch.resume(part)
    resumed.config.orbits = config["orbits"]
    resumed.run(part, progress=False)
    return io.read_run(full), io.read_run(part)


def shear_box_sim(size: float = 200.0):
    """An empty REBOUND simulation in SI units: a shear-periodic box of one ``size`` m
    root box, REBOUND's gravity off (ringplug's tests add particles and effects)."""
    import rebound

    sim = rebound.Simulation()
    sim.G = 6.67430e-11
    sim.gravity = "none"
    sim.root_size = size
    sim.N_root_x = sim.N_root_y = sim.N_root_z = 1
    sim.boundary = "shear"
    return sim


def replace_extras_unchecked(sim):
    """Replace ``sim``'s REBOUNDx extras as ``reboundx.Extras(sim)`` did before ringplug
    refused it: REBOUNDx's own ``__init__`` without ringplug's check (as a C caller of
    ``rebx_initialize`` would).  The new Extras is ``sim._extras_ref``."""
    import warnings

    import reboundx

    from ringplug import hill

    new = reboundx.Extras.__new__(reboundx.Extras, sim)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "REBOUNDx overwrites")
        hill._EXTRAS_INIT(new, sim)
    return new


def spread_spheres(rng, n: int, half_width: float, gap: float = 2.2):
    """``n`` points in a ``2 half_width`` m square (z normal with 1 m spread), each
    pair more than ``gap`` m apart: unit spheres that start without overlapping."""
    import numpy as np

    pts: list = []
    while len(pts) < n:
        q = np.array([*rng.uniform(-half_width, half_width, 2), rng.normal(0, 1)])
        if all(np.linalg.norm(q - p) > gap for p in pts):
            pts.append(q)
    return pts
