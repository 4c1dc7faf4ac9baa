"""Make the README's figures (docs/figures/): one of each kind ringplug draws.

* ``default-snapshot.png``, ``default-timeseries.png``: ``ringplug plot`` of the built-in
  default scene (40 orbits, a snapshot every orbit);
* ``default-movie.gif``: ``ringplug movie`` of the same run (41 frames; every second one
  is kept, in four grey levels, to keep the file small);
* ``theta-scan.png``: ``ringplug compare --x theta`` of the default scene at
  theta = 0.5, 1, 2 (20 orbits each: steady from a few orbits on);
* ``frequencies.png``: ``ringplug frequencies --plot`` for the Saturn family at
  theta = 0.7, r = 1e8 and 1.4e8 m.

About three minutes of one core.  Run from anywhere::

    python examples/make_readme_figures.py [--out docs/figures] [--work DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

from ringplug import Patch, cli

HERE = os.path.dirname(os.path.abspath(__file__))


def shrink(paths: list[str]) -> None:
    """Make the committed files small (once: not idempotent for a GIF): PNGs to 48
    colours, a GIF to every second frame in four grey levels (1.2 MB to 0.2 MB)."""
    from PIL import Image, ImageSequence

    for path in paths:
        name = os.path.basename(path)
        if name.endswith(".png"):
            with Image.open(path) as im:
                small = im.convert("RGB").quantize(colors=48)
            small.save(path, optimize=True)
        elif name.endswith(".gif"):
            with Image.open(path) as im:
                duration = im.info.get("duration", 166)
                frames = [f.convert("L").quantize(colors=4)
                          for f in ImageSequence.Iterator(im)][::2]
            frames[0].save(path, save_all=True, append_images=frames[1:], optimize=True,
                           duration=2 * duration, loop=0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(HERE, "..", "docs", "figures"),
                    help="directory of the figures (default: docs/figures)")
    ap.add_argument("--work", default=None, help="directory for the run files (default: "
                                                 "a temporary one)")
    ap.add_argument("--orbits", type=float, default=cli.DEFAULT_SCENE["orbits"],
                    help="default-scene run length")
    ap.add_argument("--scan-orbits", type=float, default=20.0, help="theta-scan run length")
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    work = a.work or tempfile.mkdtemp(prefix="ringplug-figures-")
    os.makedirs(work, exist_ok=True)

    period = Patch(cli.DEFAULT_SCENE, progress=False).period
    scene = os.path.join(work, "default.h5")
    Patch(cli.DEFAULT_SCENE, orbits=a.orbits, snapshot_every=period,
          progress=False).run(scene, progress=False, overwrite=True)
    steps = [
        ["plot", scene, "--prefix", os.path.join(a.out, "default"), "--dpi", "72"],
        ["movie", scene, "-o", os.path.join(a.out, "default-movie.gif"), "--fps", "6",
         "--dpi", "40"],
        ["frequencies", "--mass", "5.68e26", "--density", "687", "--theta", "0.7",
         "--radius", "1e8", "1.4e8", "--plot", os.path.join(a.out, "frequencies.png"),
         "--dpi", "60"],
    ]
    scan = []
    for theta in (0.5, 1.0, 2.0):
        path = os.path.join(work, f"theta{theta:g}.h5")
        Patch(cli.DEFAULT_SCENE, theta=theta, orbits=a.scan_orbits,
              progress=False).run(path, progress=False, overwrite=True)
        scan.append(path)
    steps.append(["compare", *scan, "--plot", os.path.join(a.out, "theta-scan.png"),
                  "--x", "theta", "--quantity", "T_g", "t_v", "omega_c", "c_x", "--dpi", "72"])
    for argv_ in steps:
        status = cli.main(argv_)
        if status:
            return status
    shrink([os.path.join(a.out, f) for f in ("default-snapshot.png", "default-timeseries.png",
                                             "default-movie.gif", "frequencies.png",
                                             "theta-scan.png")])
    print(f"figures in {os.path.abspath(a.out)}; runs in {work}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
