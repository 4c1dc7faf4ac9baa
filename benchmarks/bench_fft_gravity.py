"""Self-gravity at large N: the cut-off gravity, REBOUND's tree, and a particle-mesh
(FFT) solve on the sheared periodic grid, timed and checked against direct summation.

A measurement to decide which self-gravity method large self-gravitating patches
(N = 1e5 - 1e6, the paper's T2 box and larger) should use, not a product feature.

Box: "T2-like", a shear box ten times longer in x than in y, filled with
`ringplug.Patch`'s initial particles (T1 placement over the whole box, 1 m ice
spheres, 900 kg/m^3, spherical Saturn at 100,000 km) at tau0 = 0.35 for N = 1e5
(the paper's 3000 x 300 m T2 box) and tau0 = 0.5 for N = 1e6 (7.9 km x 793 m).
The shear slip is taken at t = 0.3 orbits (not a whole number of columns).

Methods, each one refresh of the self-gravity of every particle, one thread:

* ``cutoff``: ringplug's cut-off gravity (the paper's 50 rp pairwise sum, C,
  `ringplug.gravity.cutoff_accelerations`).
* ``tree``: REBOUND's Barnes-Hut tree (opening angle 0.5 rad, quadrupoles,
  2 x 2 shear ghost boxes: ringplug's "tree" module's settings), one
  ``reb_simulation_update_acceleration`` of a REBOUND simulation holding the
  same particles (it builds the tree and sums).
* ``pm``: a particle-mesh solve written here for the measurement: cloud-in-cell
  mass assignment and force interpolation in numpy (vectorised; a C version would
  be several times faster there), the Poisson solve with ``scipy.fft``.  Grid:
  x and eta = y - s x / Lx (s the slip of the +Lx image), in which the shear box
  is periodic on a rectangular lattice; the shear enters the Green's function as
  the wavenumber k_x - (s/Lx) k_eta (the sheared-grid method of FFT codes of the
  shearing sheet).  Vertical: isolated (vacuum), no periodic images in z.  The
  particles' z range is divided into layers; per horizontal mode k the
  potential of a layer of surface density sigma_k at height z' is
  -2 pi G sigma_k exp(-|k| |z - z'|)/|k| (k = 0: 2 pi G |z - z'|, the slab
  field), summed over layer pairs (a direct convolution in z: few layers).  The
  in-plane field is -i k Phi_k, the vertical one the z-derivative of the same
  kernel.  Cell size h (m) in x and y, h/2 in z (--pm-cell).

Accuracy (N = 1e5): against direct summation of point masses (Newton, no
softening) over the box and its shear images, for a random sample of --sample
particles: the relative rms error of the acceleration vector (|a - a_ref| rms over
|a_ref| rms), and of its in-plane and vertical parts apart.  A sum over the images
within |ix| <= k, |iy| <= 10 k misses ~1/k of the in-plane field (each image box
has a dipole moment about the particle; the vertical field converges fast), so the
reference is extrapolated to k -> infinity from k = 2 and 4 (Richardson,
2 a(4) - a(2)); its uncertainty is its change from the estimate from k = 1 and 2.

    python benchmarks/bench_fft_gravity.py [--quick] [--sizes 100000 1000000] [--no-write]

Results: section "Self-gravity at large N: cut-off, tree, particle-mesh
(bench_fft_gravity.py)" of benchmarks/BENCHMARKS.md.  Run time ~3 min of CPU (at 1e6
the tree's refresh alone ~50 s, the PM at h = 2 m ~14 s and 1.8 GB); --quick: N = 1e5 only,
~1.5 min.
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import resource
import sys
import time

import numpy as np
import rebound
import scipy.fft

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import machine, write_section  # noqa: E402

import ringplug  # noqa: E402
from ringplug.gravity import cutoff_accelerations  # noqa: E402

G = 6.67430e-11
CUTOFF = 50.0     # m: 50 rp, the paper's cut-off
OPENING = 0.5     # rad
GHOSTS = 2


def patch_state(n: int, tau0: float) -> dict:
    """Positions, masses, box and slip of a filled 10:1 shear box."""
    ly = math.sqrt(n * math.pi / tau0 / 10.0)
    ly = round(ly)
    p = ringplug.Patch(box="T1", N=n, box_x=10.0 * ly, box_y=float(ly), dt=2.5, seed=1,
                       progress=False)
    sim = p.sim
    xyz = np.empty((sim.N, 3))
    v = np.empty((sim.N, 3))
    m = np.empty(sim.N)
    r = np.empty(sim.N)
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v, m=m, r=r)
    lx, ly = sim.root_size * sim.N_root_x, sim.root_size * sim.N_root_y
    t = 0.3 * p.period
    psi = -1.5 * sim.OMEGA
    s = math.fmod(psi * lx * t, ly)
    s = s - ly if s >= 0.5 * ly else (s + ly if s < -0.5 * ly else s)
    return {"xyz": xyz, "v": v, "m": m, "r": r, "Lx": lx, "Ly": ly,
            "root_size": sim.root_size, "N_root": (sim.N_root_x, sim.N_root_y, sim.N_root_z),
            "slip": s, "t": t, "OMEGA": sim.OMEGA, "G": sim.G, "tau0": tau0}


# ------------------------------------------------------------ the methods --
def run_cutoff(st: dict) -> np.ndarray:
    return cutoff_accelerations(st["xyz"], st["m"], CUTOFF, G=st["G"],
                                box=(st["Lx"], st["Ly"]), slip=st["slip"])


def tree_sim(st: dict) -> rebound.Simulation:
    sim = rebound.Simulation()
    sim.G = st["G"]
    sim.root_size = st["root_size"]
    sim.N_root_x, sim.N_root_y, sim.N_root_z = st["N_root"]
    sim.boundary = "shear"
    sim.OMEGA = st["OMEGA"]
    sim.gravity = "tree"
    sim.opening_angle2 = OPENING**2
    sim.N_ghost_x = sim.N_ghost_y = GHOSTS
    sim.t = st["t"]
    xyz, m = st["xyz"], st["m"]
    for i in range(len(m)):
        sim.add(m=m[i], r=st["r"][i], x=xyz[i, 0], y=xyz[i, 1], z=xyz[i, 2])
    return sim


def run_tree(sim: rebound.Simulation) -> None:
    rebound.clibrebound.reb_simulation_update_acceleration(ctypes.byref(sim))


def tree_accelerations(sim: rebound.Simulation) -> np.ndarray:
    """ax, ay, az of every particle, read through a strided view of REBOUND's array."""
    size = ctypes.sizeof(rebound.Particle)
    off = rebound.Particle.ax.offset
    buf = (ctypes.c_char * (size * sim.N)).from_address(ctypes.addressof(sim._particles.contents))
    raw = np.frombuffer(buf, dtype=np.uint8)
    out = np.empty((sim.N, 3))
    for k in range(3):
        out[:, k] = np.ndarray((sim.N,), dtype=np.float64, buffer=raw, offset=off + 8 * k,
                               strides=(size,))
    return out


def _cic(u: np.ndarray, n: int, periodic: bool) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Cloud-in-cell indices (2 per particle) and weights along one axis; u in cells."""
    f = np.floor(u - 0.5)
    w1 = u - 0.5 - f
    i0 = f.astype(np.int64)
    i1 = i0 + 1
    if periodic:
        i0 %= n
        i1 %= n
    return [i0, i1], [1.0 - w1, w1]


def run_pm(st: dict, h: float) -> tuple[np.ndarray, dict]:
    """Particle-mesh accelerations (see the module docstring) and the grid used."""
    xyz, m = st["xyz"], st["m"]
    lx, ly, s, g = st["Lx"], st["Ly"], st["slip"], st["G"]
    x = xyz[:, 0] - lx * np.round(xyz[:, 0] / lx)
    eta = xyz[:, 1] - s * x / lx
    eta -= ly * np.round(eta / ly)
    z = xyz[:, 2]
    nx, ny = int(round(lx / h)), int(round(ly / h))
    hx, hy = lx / nx, ly / ny
    hz = 0.5 * h
    z0 = z.min() - hz
    nz = int(math.ceil((z.max() + hz - z0) / hz)) + 1
    ix, wx = _cic((x + 0.5 * lx) / hx, nx, True)
    iy, wy = _cic((eta + 0.5 * ly) / hy, ny, True)
    iz, wz = _cic((z - z0) / hz + 0.5, nz, False)   # cell k centred on z0 + k hz
    flat, wts = [], []
    for a in range(2):
        for b in range(2):
            for c in range(2):
                flat.append((ix[a] * ny + iy[b]) * nz + iz[c])
                wts.append(wx[a] * wy[b] * wz[c])
    mass = np.zeros(nx * ny * nz)
    for fi, wi in zip(flat, wts, strict=True):
        mass += np.bincount(fi, weights=m * wi, minlength=nx * ny * nz)
    mass = mass.reshape(nx, ny, nz)
    # horizontal modes: sigma_k(z_j) = FFT(mass in layer j)/(Lx Ly), per layer
    mk = scipy.fft.rfftn(mass, axes=(0, 1)) / (lx * ly)            # (nx, ny//2+1, nz)
    kx = 2 * np.pi * scipy.fft.fftfreq(nx, d=hx)[:, None]
    ke = 2 * np.pi * scipy.fft.rfftfreq(ny, d=hy)[None, :]
    kxe = kx - (s / lx) * ke                                          # sheared k_x
    k = np.sqrt(kxe**2 + ke**2)
    k0 = k == 0.0
    ksafe = np.where(k0, 1.0, k)
    phi = np.zeros_like(mk)
    gzk = np.zeros_like(mk)
    for d in range(-(nz - 1), nz):          # layer offset: z_i - z_j = d hz
        e = np.exp(-ksafe * abs(d) * hz)
        gk = np.where(k0, 2 * np.pi * g * abs(d) * hz, -2 * np.pi * g * e / ksafe)
        sg = 0.0 if d == 0 else math.copysign(1.0, d)
        gz = np.where(k0, -2 * np.pi * g * sg, -2 * np.pi * g * sg * e)
        if d >= 0:
            src, dst = slice(0, nz - d), slice(d, nz)
        else:
            src, dst = slice(-d, nz), slice(0, nz + d)
        phi[:, :, dst] += gk[:, :, None] * mk[:, :, src]
        gzk[:, :, dst] += gz[:, :, None] * mk[:, :, src]
    # fields on the grid: in-plane -i k Phi, vertical from the kernel's derivative
    back = {"nx": nx, "ny": ny}
    fx = scipy.fft.irfftn(-1j * kxe[:, :, None] * phi, s=(nx, ny), axes=(0, 1)) * nx * ny
    fy = scipy.fft.irfftn(-1j * ke[:, :, None] * phi, s=(nx, ny), axes=(0, 1)) * nx * ny
    fz = scipy.fft.irfftn(gzk, s=(nx, ny), axes=(0, 1)) * nx * ny
    acc = np.zeros((len(m), 3))
    for fi, wi in zip(flat, wts, strict=True):
        acc[:, 0] += wi * fx.ravel()[fi]
        acc[:, 1] += wi * fy.ravel()[fi]
        acc[:, 2] += wi * fz.ravel()[fi]
    back.update(nz=nz, hx=hx, hy=hy, hz=hz, cells=nx * ny * nz)
    return acc, back


# ------------------------------------------------------------- reference --
def direct(st: dict, sample: np.ndarray, gx: int = 1, gy: int = 10) -> np.ndarray:
    """Direct sum over the box and its shear images (|ix| <= gx, |iy| <= gy)."""
    xyz, m = st["xyz"], st["m"]
    lx, ly, s, g = st["Lx"], st["Ly"], st["slip"], st["G"]
    out = np.zeros((len(sample), 3))
    for c0 in range(0, len(sample), 10):
        rows = sample[c0:c0 + 10]
        q = xyz[rows]
        acc = np.zeros((len(rows), 3))
        for ix in range(-gx, gx + 1):
            dx = (xyz[None, :, 0] + ix * lx) - q[:, None, 0]
            dz = xyz[None, :, 2] - q[:, None, 2]
            for iy in range(-gy, gy + 1):
                dy = (xyz[None, :, 1] + (ix * s + iy * ly)) - q[:, None, 1]
                r2 = dx * dx + dy * dy + dz * dz
                if ix == 0 and iy == 0:
                    r2[np.arange(len(rows)), rows] = np.inf
                w = m[None, :] / (r2 * np.sqrt(r2))
                acc[:, 0] += np.einsum("ij,ij->i", w, dx)
                acc[:, 1] += np.einsum("ij,ij->i", w, dy)
                acc[:, 2] += np.einsum("ij,ij->i", w, dz)
        out[c0:c0 + len(rows)] = g * acc
    return out


def errors(a: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
    def rel(u: np.ndarray, v: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((u - v) ** 2, axis=1))
                             / np.mean(np.sum(v**2, axis=1))))
    return rel(a, ref), rel(a[:, :2], ref[:, :2]), rel(a[:, 2:], ref[:, 2:])


def cpu(f, *args):
    t0 = time.process_time()
    out = f(*args)
    return out, time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 1e5 only")
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--sample", type=int, default=40, help="particles checked by direct sum")
    ap.add_argument("--pm-cell", type=float, nargs="+", default=[2.0, 4.0],
                    help="PM cell sizes h (m) to try")
    ap.add_argument("--no-tree-above", type=int, default=2_000_000,
                    help="skip the tree above this N")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    sizes = args.sizes or ([100_000] if args.quick else [100_000, 1_000_000])
    rows = ["| N | box (m) | method | CPU s per refresh | per particle (us) | rel. rms error "
            "(all / in-plane / vertical) |", "|---|---|---|---|---|---|"]
    for n in sizes:
        tau0 = 0.35 if n <= 100_000 else 0.5
        st = patch_state(n, tau0)
        box = f"{st['Lx']:.0f} x {st['Ly']:.0f}"
        rng = np.random.default_rng(3)
        check = n <= 100_000
        if check:
            sample = rng.choice(len(st["m"]), size=args.sample, replace=False)
            # Image sums truncated at a distance R miss ~1/R of the in-plane field
            # (the images' dipole moments): extrapolate R -> infinity from 2R and 4R
            # (Richardson), and give the change from the estimate made of R and 2R.
            t0 = time.process_time()
            r1, r2, r4 = (direct(st, sample, k, 10 * k) for k in (1, 2, 4))
            t_ref = time.process_time() - t0
            ref = 2.0 * r4 - r2
            trunc = " / ".join(f"{e:.3f}" for e in errors(2.0 * r2 - r1, ref))
            raw = " / ".join(f"{e:.3f}" for e in errors(r4, ref))
            print(f"N={n}: direct sums of {args.sample} particles {t_ref:.1f} s; extrapolated "
                  f"reference from (1, 2) against (2, 4) images: {trunc}; 4 x 40 images alone "
                  f"against it: {raw}", flush=True)
        results = []
        acc, t = cpu(run_cutoff, st)
        results.append(("cut-off 50 rp (C)", t, acc))
        if n <= args.no_tree_above:
            sim = tree_sim(st)
            _, t = cpu(run_tree, sim)
            acc = tree_accelerations(sim)
            results.append((f"REBOUND tree, {GHOSTS} x {GHOSTS} ghosts, 0.5 rad", t, acc))
            del sim
        for h in args.pm_cell:
            (acc, grid), t = cpu(run_pm, st, h)
            results.append((f"PM, h = {h:g} m ({grid['nx']} x {grid['ny']} x {grid['nz']}, "
                            "numpy CIC + scipy.fft)", t, acc))
        for label, t, acc in results:
            err = " / ".join(f"{e:.3f}" for e in errors(acc[sample], ref)) if check else "-"
            print(f"N={n} {label}: {t:.3f} CPU s, errors {err}", flush=True)
            rows.append(f"| {n} | {box} | {label} | {t:.3f} | {t / n * 1e6:.2f} | {err} |")
        if check:
            rows.append(f"| {n} | {box} | (reference: extrapolated from 1 x 10 and 2 x 20 "
                        "images against from 2 x 20 and 4 x 40) | | | " + trunc + " |")
            rows.append(f"| {n} | {box} | (direct sum over 4 x 40 images, not extrapolated) "
                        "| | | " + raw + " |")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    text = "\n".join([f"{machine()}; one thread; `python benchmarks/bench_fft_gravity.py"
                      + (" --quick" if args.quick else "") + f"`; peak RSS {rss:.2f} GB.", ""]
                     + rows)
    if args.no_write:
        print(text)
    else:
        write_section("Self-gravity at large N: cut-off, tree, particle-mesh "
                      "(bench_fft_gravity.py)", text)


if __name__ == "__main__":
    main()
