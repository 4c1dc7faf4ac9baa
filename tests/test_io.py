"""HDF5 run files: round trip, atomic replacement, plain-h5py readability."""

from __future__ import annotations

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
