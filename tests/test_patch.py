"""Ring patches: configuration, T1/T2 initial conditions, runs, HDF5 output, resume."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

import ringplug
from ringplug import io
from ringplug.diagnostics import particle_state
from ringplug.patch import Interrupted, Patch, PatchConfig, config_from_mapping, load_config

# A small, quick patch: 1/9 of the T1 area at tau0 = 0.2, 2 orbits (period 32,270 s).
SMALL = {"box_x": 100.0, "box_y": 100.0, "tau0": 0.2, "orbits": 2.0, "output_every": 8067.5,
         "checkpoint_every": 16135.0, "snapshot_every": 16135.0, "seed": 5}


def test_t1_initial_conditions_fill_the_box_without_overlaps_and_with_zero_invariants() -> None:
    p = Patch(tau0=0.05)  # the paper's T1: 300 x 300 rp, N = 1432
    assert p.sim.N == 1432
    s = particle_state(p.sim)
    pos = np.column_stack([s.x, s.y, s.z])
    from scipy.spatial import cKDTree

    big = 1e3
    wrapped = np.column_stack([(s.x + 150) % 300, (s.y + 150) % 300, s.z + big / 2])
    pairs = cKDTree(wrapped, boxsize=(300, 300, big)).query_pairs(2.0 * 1.0)
    assert not pairs  # no two spheres overlap, across the periodic faces too
    assert np.abs(pos[:, :2]).max() <= 150.0
    f = p.frequencies
    M = s.m.sum()
    u = np.sum(s.m * s.vx) / M
    w = np.sum(s.m * (s.vy - f.Psi * s.x)) / M
    # Means of 1432 velocities of ~4e-4 m/s subtracted exactly: round-off only.
    assert abs(u) < 1e-18 and abs(w) < 1e-18
    assert abs(s.z.mean()) < 1e-13  # m: the mid-plane; x, y fill the periodic box


def test_t2_particles_start_in_the_central_strip() -> None:
    p = Patch(box="T2", tau0=0.05)
    assert (p.lx, p.ly) == (3000.0, 300.0)
    assert p.sim.N_root_x == 10 and p.sim.N == 1432
    s = particle_state(p.sim)
    # The strip is 300 m wide, moved by its random mean (~87 m/sqrt(1432) = 2.3 m).
    assert np.abs(s.x).max() <= 150.0 + 10.0
    assert np.ptp(s.x) <= 300.0
    assert abs(s.x.mean()) < 1e-12  # m: the strip's centre of mass on the guiding centre


def test_seed_reproduces_initial_conditions_and_changes_them() -> None:
    a = particle_state(Patch(seed=1, **{k: SMALL[k] for k in ("box_x", "box_y", "tau0")}).sim)
    b = particle_state(Patch(seed=1, **{k: SMALL[k] for k in ("box_x", "box_y", "tau0")}).sim)
    c = particle_state(Patch(seed=2, **{k: SMALL[k] for k in ("box_x", "box_y", "tau0")}).sim)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.vy, b.vy)
    assert not np.array_equal(a.x, c.x)


def test_body_choices_give_the_expected_frequencies() -> None:
    sphere = Patch(N=10, box_x=50.0, box_y=50.0).frequencies
    assert sphere.Omega == pytest.approx(1.947e-4, rel=1e-3)
    oblate = Patch(N=10, box_x=50.0, box_y=50.0, theta=0.7).frequencies
    direct = ringplug.Spheroid(mass=5.68e26, density=687.0, theta=0.7).frequencies(1e8)
    assert oblate.kappa == direct.kappa
    given = Patch(N=10, box_x=50.0, box_y=50.0, frequencies=[2e-4, 1.9e-4, 2.1e-4]).frequencies
    assert (given.Omega, given.kappa, given.nu) == (2e-4, 1.9e-4, pytest.approx(2.1e-4))
    with pytest.warns(ringplug.LaplaceWarning):
        scaled = Patch(N=10, box_x=50.0, box_y=50.0, scaled_frequencies=[1.1, 1.0, 1.0])
    assert scaled.frequencies.kappa == pytest.approx(1.1 * sphere.kappa)


def test_frequencies_given_directly_refuse_spheroid_keys_and_warn_off_laplace() -> None:
    # theta beside frequencies would be ignored: a theta scan would run one ring many
    # times under different names.
    with pytest.raises(ValueError, match="theta would be ignored"):
        Patch(N=10, box_x=50.0, box_y=50.0, theta=0.5, frequencies=[2e-4, 2e-4, 2e-4])
    with pytest.raises(ValueError, match="mass, density would be ignored"):
        Patch(N=10, box_x=50.0, box_y=50.0, mass=1e20, density=1000.0,
              frequencies=[2e-4, 2e-4, 2e-4])
    # kappa = 5 Omega is no body's field (kappa^2 + nu^2 = 2 Omega^2 outside any body)
    with pytest.warns(ringplug.LaplaceWarning, match="frequencies = "):
        Patch(N=10, box_x=50.0, box_y=50.0, frequencies=[2e-4, 1e-3, 2e-4])
    with warnings.catch_warnings():
        warnings.simplefilter("error", ringplug.LaplaceWarning)
        # README's example, typed with 3-4 digits (residual -0.4 %), passes
        Patch(N=10, box_x=50.0, box_y=50.0, frequencies=[1.947e-4, 1.80e-4, 2.08e-4])


def test_a_spheroid_key_given_at_its_default_beside_frequencies_is_refused_too(tmp_path):
    # mass = 5.68e26 (the default) beside frequencies was ignored without a word, where
    # mass = 1e20 was refused (the check saw only values): now a key given is refused
    # whatever its value, in a file, a sweep or Patch(...) (new-user trial).
    freqs = [2e-4, 2e-4, 2e-4]
    with pytest.raises(ValueError, match="gives frequencies, .* so mass would be ignored"):
        Patch(N=10, box_x=50.0, box_y=50.0, mass=5.68e26, frequencies=freqs)
    with pytest.raises(ValueError, match="gives preset, .* so theta would be ignored"):
        Patch({"N": 10, "box_x": 50.0, "box_y": 50.0, "body": {"theta": 1.0}},
              preset="saturn")
    path = tmp_path / "f.toml"
    path.write_text("N = 10\n[body]\nmass = 5.68e26\nfrequencies = [2e-4, 2e-4, 2e-4]\n")
    with pytest.raises(ValueError, match="the configuration file gives frequencies"):
        load_config(path)
    # a configuration that gives every key (a stored one, PatchConfig's own) still loads
    c = Patch(N=10, box_x=50.0, box_y=50.0, frequencies=freqs).config
    assert config_from_mapping(c.to_dict()) == c


def test_the_stored_configuration_of_a_frequencies_run_can_be_run_again(tmp_path) -> None:
    # The file's config_toml stored mass, density and theta at their defaults beside
    # frequencies, and load_config, `ringplug run stored.toml` (and --resume) refused it
    # as a user's clash (new-user trial): they are no longer written; files written
    # before, which give every key, load as what they ran; a user's mass is refused.
    from ringplug import cli

    out = tmp_path / "f.h5"
    p = Patch(N=10, box_x=50.0, box_y=50.0, t_end=25.0, output_every=25.0,
              frequencies=[2e-4, 2e-4, 2e-4])
    p.run(out, progress=False)
    text = io.read_run(out).attrs["config_toml"]
    assert "mass" not in text and "theta" not in text
    stored = tmp_path / "stored.toml"
    stored.write_text(text)
    assert load_config(stored) == p.config
    assert cli.main(["run", str(stored), "-o", str(out), "--resume", "--no-progress"]) == 0
    d = PatchConfig()
    old = tmp_path / "old.toml"   # as ringplug wrote it before: every key
    old.write_text(text + f"mass = {d.mass!r}\ndensity = {d.density!r}\ntheta = {d.theta!r}\n")
    assert load_config(old) == p.config
    mine = tmp_path / "mine.toml"
    mine.write_text(text + f"mass = {d.mass!r}\n")
    with pytest.raises(ValueError, match="gives frequencies, .* so mass would be ignored"):
        load_config(mine)
    old.write_text(text + f"mass = 1e20\ndensity = {d.density!r}\ntheta = {d.theta!r}\n")
    with pytest.raises(ValueError, match="so mass would be ignored"):
        load_config(old)


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("eps_n", 0.0, "eps_n"), ("eps_n", 1.5, "eps_n"), ("dt", -1.0, "dt"),
        ("tau0", math.nan, "tau0"), ("box", "T3", "box"), ("gravity", "magic", "gravity"),
        ("gravity_every", 0, "gravity_every"), ("N", 0, "N"), ("theta", 0.0, "theta"),
        ("frequencies", [1.0, 2.0], "frequencies"), ("nonsense", 1, "unknown"),
    ],
)
def test_bad_configuration_is_refused_naming_the_key(key, value, words) -> None:
    with pytest.raises(ValueError, match=words):
        config_from_mapping({key: value})


def test_box_that_is_not_whole_root_boxes_is_refused() -> None:
    with pytest.raises(ValueError, match="box_x"):
        Patch(box_x=250.0, box_y=100.0, N=5)


def test_toml_with_tables_loads(tmp_path) -> None:
    path = tmp_path / "run.toml"
    path.write_text('[body]\ntheta = 2.0\n[particles]\ntau0 = 0.1\n[run]\ndt = 2.0\nseed = 4\n')
    c = load_config(path)
    assert (c.theta, c.tau0, c.dt, c.seed) == (2.0, 0.1, 2.0, 4)
    assert config_from_mapping({"theta": 2.0}).to_toml().count("theta = 2.0") == 1


def test_run_writes_a_complete_readable_file_and_refuses_to_overwrite(tmp_path) -> None:
    out = tmp_path / "run.h5"
    p = Patch(**SMALL)
    summary = p.run(out, progress=False)
    rec = io.read_run(out)
    assert rec.attrs["complete"] == 1
    assert rec.attrs["rebound_version"] == "5.2.2" and rec.attrs["seed"] == 5
    ts = rec.timeseries
    assert len(ts["t"]) == 9  # t = 0 plus 8 quarter-orbit outputs
    assert rec.snapshots["x"].shape == (5, p.sim.N)
    for key in ("c_x", "c_z", "T_g", "tau", "t_v", "w_r", "omega_c", "Q", "p_z_coll", "nu_trans"):
        assert np.all(np.isfinite(ts[key][1:])), key
    # 9 outputs are fewer than a steady-state test needs: the summary averages the
    # last half of them (outputs 4..8), which the recorded series give independently
    assert not summary["steady"] and "only 9 outputs" in summary["steady_reason"]
    assert summary["steady_window_outputs"] == 5
    for key in ("T_g", "tau", "p_z"):
        assert summary[f"{key}_mean"] == pytest.approx(np.mean(ts[key][4:]), rel=1e-14), key
        assert np.isfinite(summary[f"{key}_err"]), key
    assert rec.summary["T_g_mean"] == summary["T_g_mean"]   # the file holds that summary
    assert np.abs(ts["u"]).max() < 1e-15 and np.abs(ts["w"]).max() < 1e-15  # contacts: pairwise
    with pytest.raises(FileExistsError):
        Patch(**SMALL).run(out, progress=False)


def test_resumed_run_is_bit_identical_to_an_uninterrupted_one(tmp_path) -> None:
    full = tmp_path / "full.h5"
    Patch(**SMALL).run(full, progress=False)
    part = tmp_path / "part.h5"
    first = Patch(**{**SMALL, "orbits": 1.0})
    first.run(part, progress=False)
    # Continue the half-length run to the full length from its checkpoint.
    resumed = Patch.resume(part)
    resumed.config.orbits = 2.0
    resumed.run(part, progress=False)
    a, b = io.read_run(full), io.read_run(part)
    for q in ("x", "y", "vz"):
        assert np.array_equal(a.snapshots[q][-1], b.snapshots[q][-1]), q
    for k in ("T_g", "impacts", "p_z_coll", "c_x"):
        assert np.array_equal(a.timeseries[k], b.timeseries[k], equal_nan=True), k


def test_a_resumed_runs_progress_starts_at_its_checkpoint(tmp_path, capsys) -> None:
    # In a batch log the bar's first line is its only line for a minute: a resumed run
    # must show the orbits its checkpoint holds there, and count its rate from them.
    part = tmp_path / "part.h5"
    Patch(**{**SMALL, "orbits": 1.0}).run(part, progress=False)
    resumed = Patch.resume(part)
    resumed.config.orbits = 2.0
    capsys.readouterr()
    resumed.run(part, progress=True)
    first = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[0]
    assert "1.00/2.00 orbits" in first, first


def test_ctrl_c_in_python_names_the_file_and_how_to_resume(tmp_path, monkeypatch) -> None:
    # Patch.run interrupted ended with a bare "stopped by signal 2": no file, no
    # resume call (the command line already named both).  The signal is delivered at
    # the second output, while the run's handler is installed.
    out = tmp_path / "run.h5"
    p = Patch(**{**SMALL, "orbits": 40.0})
    measure, calls = p.measure, []

    def measure_then_signal():
        calls.append(1)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGINT)
        return measure()

    monkeypatch.setattr(p, "measure", measure_then_signal)
    with pytest.raises(Interrupted) as e:
        p.run(out, progress=False)
    t = p.sim.t
    assert str(e.value) == (f"stopped by SIGINT after writing a checkpoint at t = {t:.9g} s "
                            f"to {str(out)!r}: continue with "
                            f"ringplug.Patch.resume({str(out)!r}).run({str(out)!r})")
    resumed = Patch.resume(out)                      # the hint is what works
    assert resumed.sim.t == t


def test_the_runs_signal_handler_is_in_place_before_its_file_appears(tmp_path,
                                                                      monkeypatch) -> None:
    # Whoever waits for a run's file and then signals it (a batch system, the sweep
    # tests) must meet the run's handler, which stops at a checkpoint: before, the
    # first file was written before the handler went in, and a SIGTERM in between
    # killed the process by the default action.
    import ringplug.runner as runner

    handlers = []
    save = runner.save_patch

    def save_and_look(*args, **kwargs):
        handlers.append(signal.getsignal(signal.SIGTERM))
        return save(*args, **kwargs)

    monkeypatch.setattr(runner, "save_patch", save_and_look)
    before = signal.getsignal(signal.SIGTERM)
    Patch(**SMALL).run(tmp_path / "run.h5", progress=False)
    first = handlers[0]
    assert getattr(first, "__func__", None) is runner._StopSignals._handle
    assert signal.getsignal(signal.SIGTERM) is before          # given back at the end


def test_run_exceptions_survive_pickling() -> None:
    # A Dask worker pickles a run's exception to send it to the client.
    import pickle

    from ringplug.runner import RunStopped

    e = pickle.loads(pickle.dumps(Interrupted(signal.SIGTERM, "run.h5", 12.5)))
    assert type(e) is Interrupted and (e.signum, e.output) == (signal.SIGTERM, "run.h5")
    assert str(e) == str(Interrupted(signal.SIGTERM, "run.h5", 12.5))
    e = pickle.loads(pickle.dumps(RunStopped("in Python", "on the command line")))
    assert type(e) is RunStopped and (str(e), e.cli_message) == ("in Python",
                                                                 "on the command line")


def test_ctrl_c_leaves_a_usable_checkpoint_that_resumes(tmp_path) -> None:
    out = tmp_path / "run.h5"
    cfg = tmp_path / "run.toml"
    cfg.write_text(PatchConfig(**{**SMALL, "orbits": 40.0}).to_toml())
    cmd = [sys.executable, "-m", "ringplug.cli", "run", str(cfg), "-o", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while not out.exists() and time.time() < deadline:
            time.sleep(0.2)
        assert out.exists(), "no checkpoint was written"
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "--resume" in err
    assert not os.path.exists(str(out) + ".tmp")
    rec = io.read_run(out)
    assert rec.attrs["complete"] == 0
    p = Patch.resume(out)
    t_saved = p.sim.t
    assert t_saved > 0
    p.config.orbits = t_saved / p.period + 0.5
    p.run(out, progress=False)
    assert io.read_run(out).attrs["complete"] == 1


def _make_legacy(path) -> None:
    # What a format_version 1 file (written before contact schemes) holds: no
    # contact_scheme key, no digests.
    import h5py

    with h5py.File(path, "r+") as f:
        del f["config"].attrs["contact_scheme"]
        toml = f.attrs["config_toml"]
        toml = toml.decode() if isinstance(toml, bytes) else toml
        f.attrs["config_toml"] = "\n".join(line for line in toml.splitlines()
                                           if not line.startswith("contact_scheme"))
        for name in ("sha256", "sha256_config", "sha256_checkpoint"):
            if name in f.attrs:
                del f.attrs[name]
        f.attrs["format_version"] = 1


def test_file_from_before_contact_schemes_resumes_with_the_force_scheme(tmp_path) -> None:
    full = tmp_path / "full.h5"
    Patch(**{**SMALL, "contact_scheme": "force"}).run(full, progress=False)
    part = tmp_path / "part.h5"
    Patch(**{**SMALL, "contact_scheme": "force", "orbits": 1.0}).run(part, progress=False)
    _make_legacy(part)
    resumed = Patch.resume(part, orbits=2.0)
    assert resumed.config.contact_scheme == "force"
    resumed.run(part, progress=False)
    a, b = io.read_run(full), io.read_run(part)
    for q in ("x", "vy"):
        assert np.array_equal(a.snapshots[q][-1], b.snapshots[q][-1]), q


# ------------------------------------------------------------------ summary ---
def _series(y: np.ndarray) -> dict[str, np.ndarray]:
    t = 8067.5 * np.arange(len(y))
    return {"t": t, "T_g": y, "c_x": np.sqrt(y), "impacts": np.arange(len(y), dtype=float)}


def test_summary_averages_the_steady_window_after_a_transient() -> None:
    from ringplug.diagnostics import block_average, summarize

    rng = np.random.default_rng(1)
    n = 400
    # a relaxation (e-folding in 8 outputs, 50x the noise) then white noise about 1
    y = 1.0 + 0.01 * rng.standard_normal(n)
    y[:120] += 0.5 * np.exp(-np.arange(120) / 8.0)
    s = summarize(_series(y))
    assert s["steady"] is True and s["steady_tested"] == "T_g"
    i0 = int(np.searchsorted(_series(y)["t"], s["t_steady"]))
    assert 0 < i0 <= n // 2  # the transient is cut off, at most half the run
    assert s["steady_window_outputs"] == n - i0
    mean, err = block_average(y[i0:])
    assert (s["T_g_mean"], s["T_g_err"]) == (mean, err)
    assert s["c_x_mean"] == block_average(np.sqrt(y)[i0:]).mean
    # the transient would bias the whole-run mean by far more than the error
    assert abs(y.mean() - mean) > 5 * err
    assert "impacts_mean" not in s and "t_mean" not in s  # bookkeeping, not averaged
    assert s["T_g_definition"].startswith("paper")


def test_summary_without_a_steady_state_averages_the_last_half_and_says_so() -> None:
    from ringplug.diagnostics import block_average, summarize

    rng = np.random.default_rng(2)
    n = 200
    y = np.linspace(2.0, 1.0, n) + 0.001 * rng.standard_normal(n)  # still cooling
    s = summarize(_series(y))
    assert s["steady"] is False and math.isnan(s["t_steady"])
    assert s["steady_reason"].startswith("not steady: trend")
    assert s["steady_window_outputs"] == n - n // 2
    assert s["T_g_mean"] == block_average(y[n // 2:]).mean
    few = summarize(_series(y[:10]))
    assert few["steady"] is False and few["steady_reason"] == "only 10 outputs, 16 needed"
    assert few["T_g_mean"] == block_average(y[5:10]).mean


# ------------------------------------------------------- gravity through run ---
@pytest.mark.parametrize("gravity, box", [("cutoff", "T2"), ("tree", "T1")])
def test_gravity_runs_round_the_cadences_to_whole_gravity_intervals(tmp_path, gravity,
                                                                    box) -> None:
    every = 7
    cfg = {"box": box, "box_x": 200.0 if box == "T2" else 50.0, "box_y": 50.0,
           "strip": 50.0 if box == "T2" else None, "N": 120, "gravity": gravity,
           "gravity_every": every, "gravity_cutoff": 20.0, "orbits": 0.25,
           "output_every": 1000.0, "snapshot_every": 2600.0, "checkpoint_every": 2600.0,
           "seed": 4}
    p = Patch(progress=False, **cfg)
    p.run(tmp_path / "g.h5", progress=False)
    rec = io.read_run(tmp_path / "g.h5")
    # 1000 s = 400 steps -> 399 (57 x 7); 2600 s = 1040 steps -> 1043 (149 x 7) ->
    # rounded again to whole outputs: 3 x 399
    n_out = 399
    steps = np.round(rec.timeseries["t"] / p.config.dt).astype(int)
    assert np.all(np.diff(steps) == n_out)
    assert steps[-1] == n_out * round(p.t_end / p.config.dt / n_out)
    snap_steps = np.round(rec.snapshots["t"] / p.config.dt).astype(int)
    assert np.all(snap_steps % (3 * n_out) == 0) and len(snap_steps) >= 2
    assert p.sim.steps_done == steps[-1]
    # the gravitational stress is measured with gravity (and only then)
    ts = rec.timeseries
    assert np.all(np.isfinite(ts["nu_grav"][1:])) and np.all(np.isfinite(ts["p_z_grav"][1:]))
    assert np.all(np.isfinite(ts["Q"]))
    if box == "T2":  # T2's areas use the ring's width w_r, not the box
        assert ts["tau"][0] == pytest.approx(120 * math.pi / (
            ts["w_r"][0] * 50.0), rel=1e-12)


def test_memory_estimate_covers_the_measured_peak_without_tripling_it(tmp_path) -> None:
    """The size guard refuses runs that would not fit in memory, so its estimate must
    not be below the real peak; a new user read "~304 MB" for a run that peaked at
    115 MB, so it must not be far above either.  A fresh interpreter runs a 20,000-particle
    tau0 = 0.5 patch with 20 snapshots kept and reports its peak resident memory
    (VmHWM, the high-water mark of its own address space: ru_maxrss would not do, since
    Linux carries it over exec from the forking parent, here the whole test session's
    400 MB); the estimate came out 1.1-1.3x that peak on Linux (the allowance 2x leaves
    room for other allocators and library versions)."""
    import subprocess
    import sys

    code = f"""
import ringplug
side = (20000 * 3.141592653589793 / 0.5) ** 0.5
p = ringplug.Patch(ringplug.PatchConfig(tau0=0.5, box_x=side, box_y=side, orbits=0.02,
                   output_every=30.0, snapshot_every=30.0), progress=False)
est = p.estimate["memory"]
p.run({str(tmp_path / "m.h5")!r}, progress=False)
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM:")][0].split()
print(est, float(hwm[1]) * 1024.0)
"""
    if not os.path.exists("/proc/self/status"):
        pytest.skip("needs Linux's /proc/self/status (VmHWM)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path).stdout.split()
    est, peak = float(out[0]), float(out[1])
    assert peak <= est <= 2.0 * peak, (est, peak)


def test_a_file_gives_one_of_each_pair_of_alternatives(tmp_path) -> None:
    """t_end replaces orbits and N replaces tau0: a configuration's TOML writes only the
    one in use, loads back to the same configuration, and a file with both is refused."""
    from ringplug import report
    from ringplug.patch import PatchConfig, load_config

    c = PatchConfig(N=50, t_end=2e4)
    text = c.to_toml()
    assert "t_end = 20000.0" in text and "orbits =" not in text
    assert "N = 50" in text and "tau0 =" not in text
    path = tmp_path / "c.toml"
    path.write_text(text)
    assert load_config(path).to_dict() == {**c.to_dict(), "orbits": 20.0, "tau0": 0.05}
    path.write_text(text + "tau0 = 0.1\n")
    with pytest.raises(ValueError, match="both N and tau0"):
        load_config(path)
    # the scene line names the N that was given, not the unused tau0
    assert "N = 50 (given; tau0 not used)" in report.scene_text(c.to_dict(), 50, 1.0)


def test_patch_refuses_both_keys_of_a_pair_and_a_keyword_replaces_its_partner() -> None:
    """Patch(N=..., tau0=...) once used N and dropped tau0 without a word (tests of
    ours ran at a tenth of the optical depth they named).  Both keys of a pair as
    keywords, or in one dict, are refused as in a file; one of them as a keyword
    replaces the other of the config it overrides."""
    for kw, words in (({"N": 100, "tau0": 0.3}, "both N and tau0"),
                      ({"t_end": 1e4, "orbits": 2.0}, "both t_end and orbits")):
        with pytest.raises(ValueError, match=words):
            Patch(progress=False, **kw)
        with pytest.raises(ValueError, match=words):
            Patch(kw, progress=False)
    by_tau0 = Patch(tau0=0.2, progress=False).sim.N
    assert by_tau0 == round(0.2 * 300.0**2 / math.pi)
    assert Patch({"N": 100}, tau0=0.2, progress=False).sim.N == by_tau0
    assert Patch(PatchConfig(N=100), tau0=0.2, progress=False).sim.N == by_tau0
    assert Patch({"tau0": 0.2}, N=50, progress=False).sim.N == 50
    p = Patch({"t_end": 1e4}, orbits=2.0, progress=False)
    assert p.t_end == pytest.approx(2.0 * p.period)
    q = Patch(PatchConfig(orbits=3.0), t_end=1e4, progress=False)
    assert q.t_end == 1e4
    # None is not given, and a whole to_dict() (every key) is the config it came from:
    # N, if set, replaces its tau0, as in PatchConfig itself
    whole = PatchConfig(tau0=0.2).to_dict()
    assert whole["N"] is None and Patch(whole, progress=False).sim.N == by_tau0
    assert Patch(PatchConfig(N=100, t_end=1e4).to_dict(), progress=False).sim.N == 100
    assert Patch(N=None, tau0=0.2, progress=False).sim.N == by_tau0


def test_a_mistyped_configuration_key_is_refused_with_the_closest_known_key(tmp_path) -> None:
    cfg = tmp_path / "typo.toml"
    cfg.write_text("[particles]\ntua0 = 0.1\nbox_xx = 30.0\nzzzz = 1\n")
    with pytest.raises(ValueError, match=r"^unknown configuration keys: box_xx \(did you mean "
                       r"box_x\?\), tua0 \(did you mean tau0\?\), zzzz \(see "):
        load_config(cfg)


def test_a_patch_has_a_short_repr_like_rebound_objects() -> None:
    p = Patch(**SMALL)
    p.steps(4)
    # N = tau0 area / (pi r_p^2) = 0.2 * 1e4 / pi = 637
    assert repr(p) == ("<ringplug.Patch N=637, box 100 x 100 m, theta=1, r_gc=1e+08 m, "
                       "t=10 s (0.0003099 of 2 orbits), integrator='ghill', gravity='none'>")
    assert repr(Patch(**SMALL, preset="chariklo")).startswith(
        "<ringplug.Patch N=637, box 100 x 100 m, preset='chariklo', r_gc=390600 m, t=0 s")


@pytest.mark.parametrize("integrator", ["ias15", "bs"])
def test_adaptive_integrators_take_the_patch_step(integrator: str) -> None:
    # Left adaptive, IAS15's step grew between impacts past a contact's duration
    # (dt_last_done 9.6 s against dt = 2.5 s) and particles passed through each
    # other within ~500 steps (a new user's 60 x 60 m box at tau0 = 0.3).
    p = Patch(PatchConfig(integrator=integrator, box_x=60.0, box_y=60.0, tau0=0.3,
                          orbits=0.1, seed=3))
    p.steps(600)
    if integrator == "ias15":
        assert p.sim.dt_last_done == p.config.dt
    else:   # BS adapts below dt; a Patch lands it on the 600th step's time
        assert p.sim.t == 600 * p.config.dt and p.sim.dt_last_done <= p.config.dt
    assert p.contacts.impacts > 0                   # the contacts did act


@pytest.mark.parametrize("name, expected", [("BS", "bs"), ("IAS15", "ias15"),
                                            ("GHill", "ghill"), ("RK4", "rk4")])
def test_integrator_names_are_read_without_regard_to_case(name: str, expected: str) -> None:
    # REBOUND reads sim.integrator = "BS" as "bs"; a Patch refused it ("not known").
    cfg = PatchConfig(integrator=name, box_x=40.0, box_y=40.0, tau0=0.05, seed=1)
    assert cfg.integrator == expected
    p = Patch(cfg)
    assert str(p.sim.integrator) == ("ghill_rk4" if expected == "rk4" else expected)


def test_a_bs_patch_does_not_repeat_rebounds_max_step_notice() -> None:
    # REBOUND's BS warns "Maximum stepsize reached" whenever it holds a step at max_dt,
    # which a Patch sets to dt on purpose: it came once per step (50 for 50 steps).
    p = Patch(PatchConfig(integrator="bs", box_x=40.0, box_y=40.0, tau0=0.05, seed=1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        p.steps(20)
    assert p.sim.steps_done == 20
    assert [str(w.message) for w in caught] == []


def test_a_bs_run_outputs_and_ends_at_the_asked_times(tmp_path) -> None:
    # A new user's BS run: REBOUND's BS shortens its step below max_dt = dt (to 3e-3 s
    # near impacts), so 400 "steps" of 2.5 s covered 903 s and the outputs fell at
    # 0, 903.38, 1903.38, 2879.0 s while the run said it covered 3000 s.
    out = tmp_path / "bs.h5"
    p = Patch(PatchConfig(integrator="bs", t_end=3000.0, output_every=1000.0, seed=1))
    p.run(out, progress=False)
    # exact: each output's time is set to the step it is due at, not summed
    assert list(io.read_run(out).timeseries["t"]) == [0.0, 1000.0, 2000.0, 3000.0]
    assert p.t_run == 3000.0 and p.sim.t == p.t_run
    assert p.contacts.impacts > 0
