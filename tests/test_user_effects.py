"""The user's own REBOUNDx effects on a Patch: recorded in the run file, and a resume that
would drop them refused (REBOUND's checkpoint does not save REBOUNDx effects)."""

from __future__ import annotations

import json
import re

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


def _own_effects(p: Patch, calls: list[str]) -> list:
    """A force and an updater created in Python (REBOUNDx cannot load them by name),
    as README's REBOUNDx section adds them; both only count their calls.  Returns
    them: REBOUNDx keeps the C callback of a Python function on that Python object."""
    rebx = ringplug.extras_for(p.sim)
    f = rebx.create_force("my_force")
    f.force_type = "pos"
    f.update_accelerations = lambda sim, force, particles, n: calls.append("f")
    rebx.add_force(f)
    op = rebx.create_operator("my_op")
    op.operator_type = "updater"
    op.step_function = lambda sim, operator, dt: calls.append("op")
    rebx.add_operator(op)
    return [f, op]


def test_resume_advice_for_the_users_own_force_and_operator_works_as_given(tmp_path) -> None:
    # The advice was rebx.add_operator(rebx.load_operator('my_op')), which REBOUNDx
    # refuses for an operator it does not have ("not found in REBOUNDx library").
    # Now it creates them again; run as given (with the user's functions) it resumes.
    path = tmp_path / "own.h5"
    p = Patch(**QUICK)
    calls: list[str] = []
    kept = _own_effects(p, calls)
    p.run(path, progress=False)
    assert "f" in calls and "op" in calls
    del kept, p
    with pytest.raises(ValueError) as e:
        Patch.resume(path, orbits=1.0).run(path, progress=False)
    msg = str(e.value)
    assert "force 'my_force'" in msg and "operator 'my_op'" in msg
    assert "load_operator('my_op')" not in msg and "load_force('my_force')" not in msg
    assert "(my_force_function, my_op_function: the functions you gave them before)" in msg
    code = re.search(r"(p = ringplug\.Patch\.resume.*?); set their parameters", msg).group(1)
    again: list[str] = []
    ns = {"ringplug": ringplug,
          "my_force_function": lambda sim, force, particles, n: again.append("f"),
          "my_op_function": lambda sim, operator, dt: again.append("op")}
    exec(code.replace("; ", "\n"), ns)                 # the advice, statement by statement
    ns["p"].config.orbits = 1.0
    ns["p"].run(path, progress=False)
    assert io.read_run(path).attrs["complete"]
    assert "f" in again and "op" in again


def test_a_recorder_leaves_the_run_unchanged_so_resume_only_warns(tmp_path) -> None:
    # A recorder operator only reads: the run's bits with and without one are the same
    # (under ghill it also turns off the boundary hand-over, which gives REBOUND's
    # bits), so a resume without it is not refused: it warns that it records nothing.
    seen: list[float] = []

    def add_recorder(q: Patch) -> object:
        rebx = ringplug.extras_for(q.sim)
        op = rebx.create_operator("my_rec")
        op.operator_type = "recorder"
        op.step_function = lambda sim, operator, dt: seen.append(sim.contents.t)
        rebx.add_operator(op)
        return op                                    # keeps its C callback alive

    a, b = Patch(**QUICK), Patch(**QUICK)
    kept = add_recorder(a)
    a.steps(400)
    b.steps(400)
    assert len(seen) == 400
    assert a.sim.t == b.sim.t
    for i in range(a.sim.N):
        pa, pb = a.sim.particles[i], b.sim.particles[i]
        assert (pa.x, pa.y, pa.z, pa.vx, pa.vy, pa.vz) == (pb.x, pb.y, pb.z, pb.vx, pb.vy, pb.vz)
    path = tmp_path / "rec.h5"
    p = Patch(**QUICK)
    kept = add_recorder(p)                           # noqa: F841
    p.run(path, progress=False)
    resumed = Patch.resume(path, orbits=1.0)
    with pytest.warns(RuntimeWarning, match=r"recorder operators .*\(operator 'my_rec'.*"
                                            r"continues unchanged without them.*"
                                            r"op.operator_type = 'recorder'"):
        resumed.run(path, progress=False)
    assert io.read_run(path).attrs["complete"]
