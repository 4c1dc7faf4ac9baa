"""The user's own REBOUNDx effects on a Patch: recorded in the run file, and a resume that
would drop them refused (REBOUND's checkpoint does not save REBOUNDx effects)."""

from __future__ import annotations

import json

import h5py
import pytest

import ringplug
from ringplug import cli, effects, io
from ringplug.patch import Patch

# A quick patch: 1/9 of the T1 area at tau0 = 0.2, half an orbit per segment.
QUICK = {"box_x": 100.0, "box_y": 100.0, "tau0": 0.2, "orbits": 0.5, "output_every": 8067.5,
         "checkpoint_every": 8067.5, "snapshot_every": 16135.0, "seed": 5}
KAPPA = 1e-9  # stochastic_forces' strength relative to the primary's gravity: a nudge


def add_stochastic(p: Patch) -> None:
    """A stochastic force as README's REBOUNDx section adds effects to a simulation."""
    rebx = ringplug.extras_for(p.sim)
    rebx.add_force(rebx.load_force("stochastic_forces"))
    for i in range(1, 6):
        p.sim.particles[i].params["kappa"] = KAPPA
        # Its correlation time is tau_kappa times the particle's period about the centre
        # of mass of the particles before it; a patch has no primary, so those orbits are
        # hyperbolic and REBOUND gives them a negative period: -1 makes the time |P|.
        p.sim.particles[i].params["tau_kappa"] = -1.0


def stochastic_run(path) -> None:
    p = Patch(**QUICK)
    add_stochastic(p)
    p.run(path, progress=False)


def test_the_users_reboundx_force_is_recorded_and_a_plain_run_records_none(tmp_path) -> None:
    stoch, plain = tmp_path / "stoch.h5", tmp_path / "plain.h5"
    stochastic_run(stoch)
    Patch(**QUICK).run(plain, progress=False)
    rec = io.read_run(stoch)  # digests still verify with the record in them
    got = json.loads(rec.attrs[effects.ATTRIBUTE])
    assert got == [{"kind": "force", "name": "stochastic_forces", "type": "vel",
                    "n_params": 0}]
    assert json.loads(io.read_run(plain).attrs[effects.ATTRIBUTE]) == []


def test_cli_resume_without_the_users_force_is_refused_in_one_line(tmp_path, capsys) -> None:
    stoch = tmp_path / "stoch.h5"
    stochastic_run(stoch)
    with h5py.File(stoch, "r") as f:
        digest = f.attrs["sha256"]
    capsys.readouterr()
    status = cli.main(["run", "--resume", "-o", str(stoch), "--orbits", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "force 'stochastic_forces'" in lines[0]
    assert "rebx.add_force(rebx.load_force('stochastic_forces'))" in lines[0]
    assert "Traceback" not in err
    with h5py.File(stoch, "r") as f:  # nothing was written
        assert f.attrs["sha256"] == digest


def test_python_resume_refuses_until_the_force_is_added_again_then_runs(tmp_path) -> None:
    stoch = tmp_path / "stoch.h5"
    stochastic_run(stoch)
    p = Patch.resume(stoch, orbits=1.0)
    with pytest.raises(ValueError, match="stochastic_forces"):
        p.run(stoch, progress=False)
    add_stochastic(p)
    p.run(stoch, progress=False)
    rec = io.read_run(stoch)
    assert rec.attrs["complete"]
    assert rec.timeseries["t"][-1] == p.sim.t
    assert p.sim.t == pytest.approx(p.period, abs=p.config.dt)  # one orbit, in whole steps
    assert [e["name"] for e in json.loads(rec.attrs[effects.ATTRIBUTE])] == ["stochastic_forces"]
