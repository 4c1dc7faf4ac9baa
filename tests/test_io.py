"""HDF5 run files: round trip, atomic replacement, plain-h5py readability."""

from __future__ import annotations

import os
import re

import h5py
import numpy as np
import pytest

from ringplug import io


def record() -> io.RunRecord:
    rec = io.RunRecord()
    rec.attrs = {"seed": 3, "config_toml": "seed = 3\n", "complete": 1}
    rec.config = {"dt": 2.5, "t_contact": None, "frequencies": [1.0, 2.0, 3.0], "box": "T1"}
    rec.timeseries = {"t": np.arange(5.0), "T_g": np.linspace(1, 2, 5)}
    rec.units = {"t": "s", "T_g": "m^2/s^2"}
    rec.snapshots = {"t": np.array([0.0]), "x": np.ones((1, 4))}
    rec.summary = {"t_steady": 2.0, "T_g_mean": 1.5, "T_g_err": 0.1}
    rec.checkpoint = {"simulation": np.arange(10, dtype=np.uint8)}
    return rec


def test_run_file_round_trips(tmp_path) -> None:
    path = tmp_path / "run.h5"
    io.write_run(path, record())
    back = io.read_run(path)
    # an unset key is not stored (no 'None' strings); a list is a float array
    assert "t_contact" not in back.config and back.config["frequencies"] == [1.0, 2.0, 3.0]
    assert back.config["box"] == "T1" and back.attrs["seed"] == 3
    np.testing.assert_array_equal(back.timeseries["T_g"], np.linspace(1, 2, 5))
    assert back.units["T_g"] == "m^2/s^2"
    np.testing.assert_array_equal(back.checkpoint["simulation"], np.arange(10, dtype=np.uint8))
    assert back.summary["T_g_err"] == 0.1


def test_run_file_is_readable_with_plain_h5py(tmp_path) -> None:
    path = tmp_path / "run.h5"
    io.write_run(path, record())
    with h5py.File(path) as f:
        assert f.attrs["format"] == io.FORMAT
        assert f["timeseries/t"].attrs["units"] == "s"
        assert f["snapshots/x"].shape == (1, 4)


def test_failed_write_leaves_previous_file_and_no_temporary(tmp_path) -> None:
    path = tmp_path / "run.h5"
    io.write_run(path, record())
    bad = record()
    bad.timeseries["oops"] = object()  # cannot be stored: the write fails midway
    with pytest.raises(TypeError):
        io.write_run(path, bad)
    assert not (tmp_path / "run.h5.tmp").exists()
    assert "oops" not in io.read_run(path).timeseries


def test_foreign_file_is_refused(tmp_path) -> None:
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "something else"
    with pytest.raises(ValueError, match="not a ringplug run file"):
        io.read_run(path)


# ------------------------------------------------------------ format v3 ---
# A tiny run (N = 80, an output every 1/8 orbit, a snapshot and a checkpoint every
# 1/4 orbit): the real Patch writing a real file.
TINY = {"box_x": 50.0, "box_y": 50.0, "N": 80, "orbits": 0.5, "output_every": 4033.75,
        "snapshot_every": 8067.5, "checkpoint_every": 8067.5, "seed": 9}


def _run(path, **kw) -> dict:
    from ringplug.patch import Patch

    return Patch(**{**TINY, **kw}, progress=False).run(path, progress=False)


def test_xarray_reads_the_time_series_against_t_and_the_snapshots_against_particles(
        tmp_path) -> None:
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    path = tmp_path / "run.h5"
    _run(path)
    rec = io.read_run(path)
    with xr.open_dataset(path, group="timeseries", engine="h5netcdf") as ts:
        assert list(ts.coords) == ["t"] and ts["T_g"].dims == ("t",)  # not phony_dim_0
        np.testing.assert_array_equal(ts["t"].values, rec.timeseries["t"])
        np.testing.assert_array_equal(ts["T_g"].values, rec.timeseries["T_g"])
        assert ts["T_g"].attrs["units"] == "m^2/s^2" and ts["t"].attrs["units"] == "s"
        assert ts["tau"].attrs["units"] == "1" and "optical depth" in ts["tau"].attrs["long_name"]
    with xr.open_dataset(path, group="snapshots", engine="h5netcdf") as sn:
        assert sn["x"].dims == ("t", "particle") and sn.sizes["particle"] == 80
        np.testing.assert_array_equal(sn["r"].values, np.ones((3, 80)))  # radius 1 m
        np.testing.assert_array_equal(sn["id"].values[-1], np.arange(80))
        assert sn["m"].attrs["units"] == "kg"
    with xr.open_dataset(path, group="summary", engine="h5netcdf") as s:
        assert s["T_g_mean"].attrs["units"] == "m^2/s^2"
        assert bool(s["steady"].values) is rec.summary["steady"]


def test_the_run_file_stores_the_frequencies_it_ran_with(tmp_path) -> None:
    # kappa, nu and the shear rate are what sets a non-spherical body's ring apart: the
    # file must hold them as values with units, not only a configuration to recompute
    # them from.  An oblate body (theta = 0.6) has kappa != Omega != nu.
    from ringplug.patch import Patch

    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    path = tmp_path / "oblate.h5"
    p = Patch(**TINY, theta=0.6, progress=False)
    p.run(path, progress=False)
    f = p.frequencies
    body = io.read_run(path).body
    assert body == {"Omega": f.Omega, "kappa": f.kappa, "nu2": f.nu2, "Psi": f.Psi,
                    "period": f.period}
    assert body["kappa"] < body["Omega"]  # an oblate body's epicycles are slower
    with xr.open_dataset(path, group="body", engine="h5netcdf") as b:
        assert float(b["kappa"]) == f.kappa and b["kappa"].attrs["units"] == "rad/s"
        assert b["nu2"].attrs["units"] == "rad^2/s^2" and "shear" in b["Psi"].attrs["long_name"]


def test_every_dataset_and_summary_value_has_units_and_a_long_name(tmp_path) -> None:
    path = tmp_path / "run.h5"
    _run(path)
    missing = []

    def visit(name, obj) -> None:
        if isinstance(obj, h5py.Dataset):
            text = obj.dtype.kind in "OS"
            if not obj.attrs.get("long_name") or (not text and "units" not in obj.attrs):
                missing.append(name)
            if obj.attrs.get("units") in ("", "-", "dimensionless", "none"):
                missing.append(name + " (dimensionless spelt otherwise than '1')")
            # a unit named at the end of the long name must be the units attribute
            said = re.search(r"\((s|m|kg|m/s|Pa)\)$", str(obj.attrs.get("long_name", "")))
            if said and obj.attrs.get("units") != said.group(1):
                missing.append(f"{name} (long_name says {said.group(1)}, units "
                               f"{obj.attrs.get('units')!r})")

    with h5py.File(path) as f:
        f.visititems(visit)
        assert len(f["summary"]) > 20
        # typed attributes: no '1'/'None' strings
        assert isinstance(f.attrs["complete"], np.bool_) and f.attrs["complete"]
        assert isinstance(f.attrs["seed"], np.integer) and f.attrs["format_version"] == 3
        assert isinstance(f["summary/steady"][()], np.bool_)
        assert all(not (isinstance(v, str) and v == "None") for v in f["config"].attrs.values())
        assert "t_end" not in f["config"].attrs  # unset: absent
        assert f["checkpoint/measure_t"].attrs["units"] == "s"
    assert missing == []


def test_a_checkpoint_appends_and_leaves_earlier_snapshots_in_place(tmp_path) -> None:
    """The first half written, then extended: the earlier snapshot chunks keep their
    bytes and their place, the file is the same inode (not a rewritten copy)."""
    from ringplug.patch import Patch

    path = tmp_path / "run.h5"
    _run(path)
    with h5py.File(path) as f:
        info = f["snapshots/x"].id.get_chunk_info(0)
    with open(path, "rb") as fh:
        fh.seek(info.byte_offset)
        first = fh.read(info.size)
    inode = os.stat(path).st_ino
    p = Patch.resume(path, orbits=1.0)
    p.run(path, progress=False)
    assert os.stat(path).st_ino == inode
    with h5py.File(path) as f:
        again = f["snapshots/x"].id.get_chunk_info(0)
        assert f["snapshots/x"].shape == (5, 80)
    assert again.byte_offset == info.byte_offset
    with open(path, "rb") as fh:
        fh.seek(info.byte_offset)
        assert fh.read(info.size) == first
    # and the extended file holds what an uninterrupted run of that length records
    ref = tmp_path / "ref.h5"
    _run(ref, orbits=1.0)
    a, b = io.read_run(path), io.read_run(ref)
    for k in a.timeseries:
        assert np.array_equal(a.timeseries[k], b.timeseries[k], equal_nan=True), k
    for k in b.snapshots:
        assert np.array_equal(a.snapshots[k], b.snapshots[k]), k


_KILLER = """
import os, signal, sys
from ringplug import io
from ringplug.patch import Patch
k, count = int(sys.argv[2]), [0]
write = io._Journal.write
def dying_write(self, b):
    count[0] += 1
    if count[0] == k:
        os.kill(os.getpid(), signal.SIGKILL)  # kill -9 before the k-th write of an append
    return write(self, b)
io._Journal.write = dying_write
Patch.resume(sys.argv[1], orbits=1.0).run(sys.argv[1], progress=False)
"""


def test_kill_9_mid_append_leaves_the_previous_checkpoint_exactly(tmp_path) -> None:
    import shutil
    import subprocess
    import sys

    from ringplug.patch import Patch

    base = tmp_path / "base.h5"
    _run(base)
    before = base.read_bytes()
    # how many writes one append makes (the first checkpoint after the resume)
    count = [0]
    write = io._Journal.write

    def counting(self, b):
        count[0] += 1
        return write(self, b)

    probe = tmp_path / "probe.h5"
    shutil.copy(base, probe)
    p = Patch.resume(probe, orbits=1.0)
    io._Journal.write = counting
    try:
        from ringplug.runner import save_patch

        p.sim.steps(p._steps(TINY["output_every"], 0))
        p.history.record(p.measure())
        save_patch(p, probe)
    finally:
        io._Journal.write = write
    n = count[0]
    assert n > 10
    ref = tmp_path / "ref.h5"
    _run(ref, orbits=1.0)
    for k in sorted({1, n // 3, 2 * n // 3, n}):
        path = tmp_path / f"k{k}.h5"
        shutil.copy(base, path)
        r = subprocess.run([sys.executable, "-c", _KILLER, str(path), str(k)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == -9, r.stderr
        assert (tmp_path / f"k{k}.h5.journal").exists()
        rec = io.read_run(path)  # rolls the half-done append back
        assert not (tmp_path / f"k{k}.h5.journal").exists()
        assert path.read_bytes() == before, k  # byte for byte the file of the checkpoint
        assert rec.attrs["complete"] is True
        q = Patch.resume(path, orbits=1.0)
        q.run(path, progress=False)
        a, b = io.read_run(path), io.read_run(ref)
        for key in ("t", "T_g", "impacts", "p_z", "omega_c"):
            assert np.array_equal(a.timeseries[key], b.timeseries[key], equal_nan=True), key
        assert np.array_equal(a.snapshots["x"], b.snapshots["x"]), k


@pytest.mark.parametrize("version, words", [
    (4, "format_version 4; this ringplug reads format_version 1 to 3"),
    (99, "format_version 99"), (0, "unreadable format_version"),
    ("3", "unreadable format_version"),
])
def test_a_file_of_another_format_version_is_refused_in_one_line(tmp_path, version,
                                                                 words) -> None:
    path = tmp_path / "run.h5"
    _run(path, orbits=0.25)
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = version
    with pytest.raises(io.RunFileError, match=words) as info:
        io.read_run(path)
    assert "\n" not in str(info.value)
    from ringplug.patch import Patch

    with pytest.raises(io.RunFileError, match=words):
        Patch.resume(path)


def test_a_version_2_file_is_read_and_resumes_into_version_3(tmp_path) -> None:
    """A file of the previous layout (whole-file rewrite, summary as attributes), as
    write_run of format_version 2 made it: read, verified, resumed, rewritten as 3."""
    path = tmp_path / "run.h5"
    _run(path, orbits=0.25)
    rec = io.read_run(path)
    _write_v2(path, rec)
    old = io.read_run(path)
    assert old.format_version == 2 and old.summary["steady_reason"] == rec.summary["steady_reason"]
    from ringplug.patch import Patch

    Patch.resume(path, orbits=0.5).run(path, progress=False)
    new = io.read_run(path)
    assert new.format_version == 3 and len(new.timeseries["t"]) == 5


def _write_v2(path, rec) -> None:
    """The format_version 2 writer, as it was (attributes as strings, no scales)."""
    import hashlib

    def attr(v):
        return "None" if v is None else np.asarray(v) if isinstance(v, list) else v

    with h5py.File(path, "w") as f:
        f.attrs["format"] = io.FORMAT
        f.attrs["format_version"] = 2
        for k, v in rec.attrs.items():
            if k not in ("format", "format_version"):
                f.attrs[k] = int(v) if isinstance(v, bool) else attr(v)
        g = f.create_group("config")
        for k, v in rec.config.items():
            g.attrs[k] = attr(v)
        g = f.create_group("timeseries")
        for k, v in rec.timeseries.items():
            g.create_dataset(k, data=v, fletcher32=True).attrs["units"] = rec.units[k]
        g = f.create_group("snapshots")
        for k in ("t", "x", "y", "z", "vx", "vy", "vz"):
            g.create_dataset(k, data=rec.snapshots[k], fletcher32=True)
        g = f.create_group("summary")
        for k, v in rec.summary.items():
            g.attrs[k] = int(v) if isinstance(v, bool) else v
        g = f.create_group("checkpoint")
        for k, v in rec.checkpoint.items():
            g.create_dataset(k, data=v, fletcher32=True)
        f.flush()
        whole = hashlib.sha256()
        io._feed_tree(whole, f, "/")
        config = hashlib.sha256()
        config.update(str(f.attrs["config_toml"]).encode())
        io._feed_attrs(config, f["config"])
        ckpt = hashlib.sha256()
        io._feed_tree(ckpt, f["checkpoint"], "/checkpoint/")
        f.attrs["sha256"] = whole.hexdigest()
        f.attrs["sha256_config"] = config.hexdigest()
        f.attrs["sha256_checkpoint"] = ckpt.hexdigest()


@pytest.mark.parametrize("where, words", [
    ("timeseries/T_g", "outputs 0 to 255"), ("timeseries/t", "outputs 0 to 255"),
    ("snapshots/x", "snapshot 1"), ("snapshots/t", "snapshot 1"),
])
def test_an_edited_row_is_refused_by_its_own_checksum(tmp_path, where, words) -> None:
    """Rows are outside the whole-file digest (so a checkpoint need not hash them): an
    edit made through HDF5 (Fletcher-32 recomputed) must still be caught, by the row's
    or block's own SHA-256."""
    path = tmp_path / "run.h5"
    _run(path)
    with h5py.File(path, "r+") as f:
        d = f[where]
        if d.ndim == 2:
            d[1, 3] = d[1, 3] + 1e-9
        else:
            d[1] = d[1] * (1 + 1e-15)
    with pytest.raises(io.RunFileError, match=words):
        io.read_run(path)
