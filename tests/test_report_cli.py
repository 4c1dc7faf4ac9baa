"""What a user sees, end to end: the default scene, `run`/`show` (+ --json), `plot`,
`frequencies --plot`, `compare`, `movie`, through ``ringplug.cli.main`` on real runs.

The runs are the README's default-scene block shortened to 4 orbits (and a tiny second
run for comparisons), so the whole module takes a few seconds a test.
"""

from __future__ import annotations

import json
import math
import os
import re
import socket
import sys

import numpy as np
import pytest
from PIL import Image

import ringplug
from ringplug import cli, io, plots, report
from ringplug.diagnostics import steady_state
from ringplug.patch import PatchConfig, config_from_mapping

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OMEGA = ringplug.Spheroid(mass=5.68e26, density=687.0, theta=1.0).frequencies(1e8).Omega
PERIOD = 2 * math.pi / OMEGA


def _toml_block_after(heading: str) -> str:
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    section = text.split(heading, 1)[1]
    return re.search(r"```toml\n(.*?)```", section, re.S).group(1)


# -- README states the one set of defaults, and the default scene, as they run ----------

def test_readme_configuration_block_is_patchconfig_defaults_and_names_every_key() -> None:
    block = _toml_block_after("### Configuration: every key and its default")
    assert config_from_mapping(tomllib.loads(block)) == PatchConfig()
    missing = [k for k in PatchConfig().to_dict() if not re.search(rf"\b{k}\b", block)]
    assert not missing, f"README's configuration block does not name {missing}: add them"


def test_readme_default_scene_block_is_what_ringplug_run_runs() -> None:
    block = tomllib.loads(_toml_block_after("### The default scene"))
    assert block == cli.DEFAULT_SCENE
    p = ringplug.Patch(cli.DEFAULT_SCENE, progress=False)
    # what README's prose says the scene is
    assert p.sim.N == 1592 and (p.lx, p.ly) == (100.0, 100.0)
    assert p.config.gravity == "none" and p.config.theta == 1.0 and p.config.seed == 0
    assert p.frequencies.Omega == pytest.approx(1.947e-4, rel=1e-3)


def test_every_recorded_quantity_has_a_summary_row_or_is_bookkeeping() -> None:
    from ringplug.recorder import QUANTITIES as RECORDED

    rows = {q.key for q in report.QUANTITIES}
    missing = sorted(set(RECORDED) - rows - report.NOT_SUMMARISED)
    assert not missing, f"add {missing} to ringplug.report.QUANTITIES (group, label, units)"
    assert {q.group for q in report.QUANTITIES} <= set(report.GROUPS) | {"internal"}


# -- real runs ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    # README's default scene, shortened to 4 orbits, sampled 16 times an orbit (65
    # outputs, enough for the steady-state test to run) with 9 snapshots for the movie.
    scene = tomllib.loads(_toml_block_after("### The default scene"))
    scene.update(orbits=4.0, output_every=PERIOD / 16, snapshot_every=PERIOD / 2)
    cfg = d / "scene.toml"
    cfg.write_text("".join(f"{k} = {v!r}\n" for k, v in scene.items()))
    out = d / "scene.h5"
    assert cli.main(["run", str(cfg), "-o", str(out), "--no-progress"]) == 0
    # a second, different, tiny run (theta = 2, self-gravity) to compare with
    other = d / "other.h5"
    ringplug.Patch(theta=2.0, box_x=100.0, box_y=100.0, tau0=0.1, gravity="cutoff",
                   orbits=1.0, output_every=PERIOD / 16, snapshot_every=PERIOD / 4,
                   seed=2, progress=False).run(other, progress=False)
    return {"scene": out, "other": other, "dir": d}


def _stdout(capsys, argv: list[str]) -> str:
    capsys.readouterr()
    assert cli.main(argv) == 0
    return capsys.readouterr().out


def test_show_groups_both_definitions_ring_units_and_no_rows_the_scene_lacks(runs, capsys):
    out = _stdout(capsys, ["show", str(runs["scene"])])
    heads = [g for g in report.GROUPS if re.search(rf"^{re.escape(g)}\s", out, re.M)]
    assert heads == [g for g in report.GROUPS if g != "gravity and Q"]
    assert "Q (no self-gravity in this run: for reference)" in out
    # both definitions, labelled, and which one the paper uses
    assert "c_x radial, local 20 r_p RVE (the paper's)" in out
    assert "c_x radial, box RMS" in out
    assert "each impact once (the paper's)" in out and "for both partners" in out
    # no gravity rows without gravity, no w_r in a T1 box, internal counters hidden
    assert "gravitational" not in out and "w_r" not in out and "n_cross" not in out
    assert not re.search(r"\bnan\b", out, re.I)
    assert "r_p Omega" in out and "per orbit" in out and "(r_p Omega)^2" in out
    assert ", r_gc = 1e+08 m;" in out  # the scene names the key the user gives
    # the shortened scene starts at twice its steady dispersion and relaxes over 3-7
    # orbits (measured on 30-60 orbit runs): four orbits are not steady
    assert "steady state: NOT reached in T_g (the local granular temperature)" in out
    assert "the means below are over the last half of the run" in out
    assert re.search(r"run about \d+ orbits more \(\d+ in all", out)


def test_show_json_converts_to_ring_units_with_the_run_s_omega_and_radius(runs, capsys):
    d = json.loads(_stdout(capsys, ["show", str(runs["scene"]), "--json"]))
    assert d["ring_units"]["Omega"] == pytest.approx(OMEGA, rel=1e-12)
    rows = {q["key"]: q for g in d["groups"] for q in g["quantities"]}
    rp_omega = 1.0 * OMEGA  # r_p = 1 m
    assert rows["c_x"]["ring"]["mean"] == pytest.approx(rows["c_x"]["mean"] / rp_omega)
    assert rows["T_g"]["ring"]["mean"] == pytest.approx(rows["T_g"]["mean"] / rp_omega**2)
    assert rows["omega_c"]["ring"]["mean"] == pytest.approx(rows["omega_c"]["mean"] * PERIOD)
    # the two impact counts are one count: both partners is exactly twice once
    assert rows["omega_c_both"]["mean"] == pytest.approx(2 * rows["omega_c"]["mean"])
    assert rows["t_v"]["unit"] == "m" and rows["t_v"]["ring"]["unit"] == "r_p"
    assert "definition" in rows["c_x_box"] and "p_z_grav" not in rows
    assert {q["key"] for q in d["internal"]} >= {"n_cross_z", "n_rve"}
    st = d["steady"]
    assert st["steady"] is False and st["tested"] == "T_g"
    assert st["advice"]["more_orbits"] > 0 and math.isfinite(st["advice"]["t_relax_orbits"])


def test_run_without_config_runs_the_default_scene(tmp_path, capsys):
    out = tmp_path / "d.h5"
    text = _stdout(capsys, ["run", "-o", str(out), "--orbits", "0.25", "--no-progress"])
    assert "the built-in default scene" in text and "N = 1592" in text
    # the header gives the frequencies with their units, and the length in good English
    assert "rad/s, kappa = " in text and " s^-2, " in text and "0.25 orbits (~" in text
    assert report.orbits_text(1.0) == "1 orbit" and report.orbits_text(40.0) == "40 orbits"
    assert "ringplug run: runs " not in text  # 0.25 orbits is one whole output interval
    stored = io.read_run(out).config
    assert config_from_mapping({**stored, "orbits": cli.DEFAULT_SCENE["orbits"]}) == \
        config_from_mapping(cli.DEFAULT_SCENE)


def test_run_says_when_its_length_is_rounded_to_whole_outputs(tmp_path, capsys):
    """Outputs are evenly spaced, so 0.3 orbits with one output per 0.25 orbit runs 0.25."""
    cfg = tmp_path / "s.toml"
    cfg.write_text("tau0 = 0.1\nbox_x = 40.0\nbox_y = 40.0\n")
    out = tmp_path / "s.h5"
    text = _stdout(capsys, ["run", str(cfg), "-o", str(out), "--orbits", "0.3", "--no-progress"])
    line = next(ln for ln in text.splitlines() if ln.startswith("ringplug run: runs "))
    assert line.startswith("ringplug run: runs 0.25 orbits (8067.5 s), not the asked 0.3 ")
    assert "a run ends at the output nearest the asked length" in line
    period = 2 * math.pi / io.read_run(out).body["Omega"]
    t_last = io.read_run(out).timeseries["t"][-1]
    assert t_last == pytest.approx(0.25 * period, rel=1e-3)  # steps of 2.5 s in 8067.6 s
    # a resume to 0.3 orbits again ends at the same output: said, and nothing is run
    again = _stdout(capsys, ["run", "-o", str(out), "--resume", "--orbits", "0.3",
                             "--no-progress"])
    assert "is complete: the asked length ends at its last output" in again
    # too short for any mean: show says so once, without announcing means it lacks
    shown = _stdout(capsys, ["show", str(out)])
    assert "no means: the run is too short" in shown and "the means below" not in shown


def test_run_states_the_length_it_runs_also_below_one_output(tmp_path, capsys):
    # --orbits 0.1 announced "0.1 orbits" and then ran 0.25, "the whole number of
    # output intervals nearest the asked" (0 would be nearer): every number stated is
    # now what runs, and why (new-user trial).
    cfg = tmp_path / "s.toml"
    cfg.write_text("tau0 = 0.1\nbox_x = 40.0\nbox_y = 40.0\n")
    out = tmp_path / "s.h5"
    text = _stdout(capsys, ["run", str(cfg), "-o", str(out), "--orbits", "0.1", "--no-progress"])
    head, note = text.splitlines()[:2]
    assert ", 0.25 orbits (~" in head and "0.1 orbits" not in head
    assert note.startswith("ringplug run: runs 0.25 orbits (8067.5 s), not the asked 0.1 ")
    assert "the shortest run is one output interval" in note and "nearest" not in note
    assert io.read_run(out).timeseries["t"][-1] == 8067.5
    # within the rounding of outputs to whole steps nothing is said: the default scene's
    # 40 orbits run 11.5 s short (160 outputs of 3227 steps), less than half a step each
    assert ringplug.Patch(cli.DEFAULT_SCENE, progress=False).length_note() is None
    # with gravity, outputs are whole refresh intervals: 20 orbits run 19.89
    note = ringplug.Patch(tau0=0.1, box_x=40.0, box_y=40.0, gravity="cutoff",
                          gravity_cutoff=20.0, orbits=20).length_note()
    assert note.startswith("runs 19.89 orbits") and "whole gravity refreshes" in note


def test_run_file_books_its_cost_over_resumed_segments(tmp_path, capsys):
    cfg = tmp_path / "s.toml"
    cfg.write_text("tau0 = 0.1\nbox_x = 40.0\nbox_y = 40.0\n")
    out = tmp_path / "s.h5"
    _stdout(capsys, ["run", str(cfg), "-o", str(out), "--orbits", "0.25", "--no-progress"])
    first = io.read_run(out).attrs
    assert first["cpu_seconds"] > 0 and first["wall_seconds"] > 0
    _stdout(capsys, ["run", "-o", str(out), "--resume", "--orbits", "0.5", "--no-progress"])
    second = io.read_run(out).attrs
    # the second segment adds its own time to the first's
    assert second["cpu_seconds"] > first["cpu_seconds"]
    assert second["wall_seconds"] > first["wall_seconds"]


def test_plot_writes_pngs_with_the_expected_panels(runs, capsys):
    prefix = runs["dir"] / "p"
    _stdout(capsys, ["plot", str(runs["scene"]), "--prefix", str(prefix)])
    for suffix in ("-snapshot.png", "-timeseries.png"):
        with Image.open(f"{prefix}{suffix}") as im:
            assert im.format == "PNG" and im.size[0] > 400
    rec = io.read_run(runs["scene"])
    fig = plots.timeseries_figure(rec)
    titles = [a.get_title(loc="left") for a in fig.axes if a.get_visible() and
              a.get_title(loc="left")]
    # T1 without gravity: no tau, no w_r (constant by construction), no Q
    assert titles == ["c_x radial dispersion", "c_y azimuthal dispersion",
                      "c_z vertical dispersion", "T_g granular temperature",
                      "t_v vertical thickness", "omega_c impact frequency"]
    snap = plots.snapshot_figure(rec)
    face, side = [a for a in snap.axes if a.get_title() in ("face-on",) or
                  a.get_title().startswith("side-on")]
    assert face.get_title() == "face-on" and "orbits" in snap._suptitle.get_text()
    assert "initial state" not in snap._suptitle.get_text()
    # particles drawn to scale: circles of diameter 2 r_p in data units
    col = face.collections[0]
    assert len(col.get_offsets()) == 1592
    assert np.allclose(col._widths * 2, 2.0)  # EllipseCollection keeps half-widths
    import matplotlib.pyplot as plt

    plt.close("all")


def test_timeseries_with_gravity_has_a_q_panel(runs):
    fig = plots.timeseries_figure(io.read_run(runs["other"]))
    assert "Toomre Q" in [a.get_title(loc="left") for a in fig.axes]
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_frequencies_plot_marks_theta_and_every_radius(tmp_path, capsys):
    png = tmp_path / "f.png"
    _stdout(capsys, ["frequencies", "--mass", "5.68e26", "--density", "687", "--theta", "0.7",
                     "--radius", "1e8", "1.4e8", "--plot", str(png)])
    with Image.open(png) as im:
        assert im.format == "PNG"
    body = ringplug.Spheroid(mass=5.68e26, density=687.0, theta=0.7)
    fig = plots.frequency_figure(body, np.linspace(0.4, 5, 12), np.array([1e8, 1.4e8]),
                                 theta_marks=[0.7])
    assert len(fig.axes) == 6
    a = fig.axes[0]
    marks = [ln for ln in a.lines if np.allclose(ln.get_xdata(), 0.7)]
    assert marks, "the requested theta is not marked"
    labels = " ".join(a.get_legend_handles_labels()[1])
    for r in (1e8, 1.4e8):  # every radius, as its zeta
        assert f"={body.zeta(r):.3g}" in labels
    zeta_lines = [ln for ln in fig.axes[4].lines
                  if len(set(np.atleast_1d(ln.get_xdata()))) == 1]
    assert len(zeta_lines) == 2
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_compare_table_json_overlay_and_theta_scan(runs, capsys):
    a, b = str(runs["scene"]), str(runs["other"])
    text = _stdout(capsys, ["compare", a, b])
    assert "[1]" in text and "[2]" in text and "theta = 2.0" in text
    # [1] has no self-gravity: its Q is marked as for reference, as `show` does
    assert "Q of [1], runs without self-gravity: for reference" in text
    # theta = 2 has another Omega: the ring units are each run's own, and said so
    assert "ring units: each run's own r_p and Omega" in text
    assert "each run's own" not in _stdout(capsys, ["compare", a, a])
    # every group's header has its "unit" column where the units are, also after a long
    # title (the gravity group's ran into it: "...for reference)unit")
    heads = [line for line in text.splitlines() if re.search(r"unit +\[1\] +\[2\] *$", line)]
    assert len(heads) == len({q.group for q in report.QUANTITIES if q.group in text}) > 3
    assert len({h.index("unit") for h in heads}) == 1 and ")unit" not in text, heads
    # every label keeps a gap before its unit (the longest once ran into it)
    labels = {q.label for q in report.QUANTITIES}
    for line in text.splitlines():
        lab = next((x for x in sorted(labels, key=len, reverse=True)
                    if line.startswith("  " + x)), None)
        if lab is not None and len(line) > len(lab) + 2:
            assert line[2 + len(lab):4 + len(lab)] == "  ", line
    d = json.loads(_stdout(capsys, ["compare", a, b, "--json"]))
    assert "theta" in d["differ"] and len(d["quantities"][0]["runs"]) == 2
    # gravity terms: NaN for the run without gravity, a number for the other
    pg = next(q for q in d["quantities"] if q["key"] == "p_z_grav")
    assert pg["runs"][0]["mean"] is None and isinstance(pg["runs"][1]["mean"], float)
    over = runs["dir"] / "over.png"
    _stdout(capsys, ["compare", a, b, "--plot", str(over)])
    scan = runs["dir"] / "scan.png"
    _stdout(capsys, ["compare", a, b, "--plot", str(scan), "--x", "theta",
                     "--quantity", "T_g", "t_v"])
    for f in (over, scan):
        with Image.open(f) as im:
            assert im.format == "PNG"
    recs = [io.read_run(a), io.read_run(b)]
    fig = plots.scan_figure(recs, "theta", ["T_g", "t_v"])
    ax = fig.axes[0]
    assert ax.get_xlabel() == "theta" and len(ax.containers) >= 1  # error bars
    xs = sorted(x for c in ax.containers for x in c.lines[0].get_xdata())
    assert xs == [1.0, 2.0]
    # runs that are not steady are drawn hollow with a thick edge, and the legend says so
    labels = [h.get_label() for h in ax.get_legend_handles_labels()[0]]
    steady = [bool(r.summary.get("steady")) for r in recs]
    assert ("not steady" in labels) == (not all(steady))
    # theta changes Omega: ring units are each run's own, and the axis says so; in SI
    # the points are the summary's own numbers
    assert "own Omega" in ax.get_ylabel()
    # t_v is stored in each run's own r_p already: no Omega in it, its axis is plain r_p
    assert fig.axes[1].get_ylabel() == "r_p"
    si = plots.scan_figure(recs, "theta", ["T_g"], si=True).axes[0]
    assert si.get_ylabel() == "m^2/s^2"
    by_x = {float(x): float(y) for c in si.containers
            for x, y in zip(c.lines[0].get_xdata(), c.lines[0].get_ydata(), strict=True)}
    for r in recs:
        assert by_x[float(r.config["theta"])] == r.summary["T_g_mean"]
    import matplotlib.pyplot as plt

    plt.close("all")


def test_a_bridges_run_is_shown_plotted_and_compared(runs, capsys, tmp_path):
    # eps_n = "bridges" is a documented key: every reporting command must read such a
    # file (they once formatted eps_n as a number and failed with a format error).
    br = tmp_path / "bridges.h5"
    ringplug.Patch(eps_n="bridges", box_x=50.0, box_y=50.0, tau0=0.25, orbits=0.25,
                   seed=3, progress=False).run(br, progress=False)
    text = _stdout(capsys, ["show", str(br)])
    assert "eps_n = min(1, (v_n/7.7e-05 m/s)^-0.234) (Bridges)" in text
    assert "0.25 orbits" in text
    json.loads(_stdout(capsys, ["show", str(br), "--json"]))
    _stdout(capsys, ["plot", str(br), "--prefix", str(tmp_path / "br")])
    text = _stdout(capsys, ["compare", str(runs["scene"]), str(br)])
    assert "[2]" in text and "eps_n = bridges" in text
    import matplotlib.pyplot as plt

    plt.close("all")


def test_compare_refuses_unknown_quantity_and_x_or_quantity_without_plot(runs, capsys):
    assert cli.main(["compare", str(runs["scene"]), "--quantity", "nonsense"]) == 2
    assert "--quantity 'nonsense'" in capsys.readouterr().err
    assert cli.main(["compare", str(runs["scene"]), "--x", "theta"]) == 2
    assert "--x needs --plot" in capsys.readouterr().err
    # a known quantity without a figure to choose it for was once ignored without a word
    assert cli.main(["compare", str(runs["scene"]), "--quantity", "T_g"]) == 2
    assert "--quantity needs --plot" in capsys.readouterr().err


def test_movie_gif_has_one_frame_per_snapshot(runs, capsys):
    gif = runs["dir"] / "m.gif"
    out = _stdout(capsys, ["movie", str(runs["scene"]), "-o", str(gif), "--fps", "5"])
    n = len(io.read_run(runs["scene"]).snapshots["t"])
    assert n == 9 and f"{n} frames" in out
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == n


def test_movie_mp4_needs_ffmpeg(runs, capsys, tmp_path):
    from matplotlib import animation

    mp4 = tmp_path / "m.mp4"
    if animation.writers.is_available("ffmpeg"):
        _stdout(capsys, ["movie", str(runs["scene"]), "-o", str(mp4)])
        assert mp4.read_bytes()[4:8] == b"ftyp"
    else:
        assert cli.main(["movie", str(runs["scene"]), "-o", str(mp4)]) == 2
        err = capsys.readouterr().err
        assert "ffmpeg" in err and ".gif" in err and err.count("\n") == 1
        assert not mp4.exists()


def test_importing_plots_leaves_the_backend_alone() -> None:
    import subprocess

    code = ("import matplotlib as m; b = dict.__getitem__(m.rcParams, 'backend'); "
            "import ringplug.plots, sys; "
            "assert dict.__getitem__(m.rcParams, 'backend') == b, 'backend changed'; "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]


# -- the not-steady advice is right about how long is long enough ------------------------

def test_longer_run_advice_gives_a_length_the_detector_accepts() -> None:
    # A relaxing series with correlated noise (AR(1), correlation ~5 samples), sampled 4
    # times an orbit: the advice from its first 30 orbits must name a length at which
    # the steady-state test passes, and that length must be needed (a third of it fails).
    rng = np.random.default_rng(3)
    period, dt = 1.0, 0.25
    n = 4000
    t = np.arange(n) * dt
    noise = np.empty(n)
    noise[0] = 0.0
    phi = math.exp(-1 / 5)
    for i in range(1, n):
        noise[i] = phi * noise[i - 1] + math.sqrt(1 - phi**2) * rng.normal()
    y = 1.0 + 4.0 * np.exp(-t / 6.0) + 0.02 * noise
    head = 120
    assert not steady_state(t[:head], y[:head]).steady
    adv = report.longer_run_advice(t[:head], y[:head], period)
    assert adv["t_relax_orbits"] == pytest.approx(6.0, rel=0.1)  # the true relaxation
    m = int(adv["total_orbits"] / dt) + 1
    assert m < n and steady_state(t[:m], y[:m]).steady
    assert not steady_state(t[:m // 3], y[:m // 3]).steady


@pytest.mark.parametrize("argv, words", [
    (["compare", "missing.h5"], ["missing.h5"]),
    (["movie", "missing.h5"], ["missing.h5"]),
    (["movie", "{scene}", "-o", "m.avi"], [".gif or .mp4"]),
    (["compare", "{scene}", "--plot", "c.xyz"], ["extension"]),
    (["movie", "{scene}", "--fps", "0"], ["--fps"]),
])
def test_bad_input_to_compare_and_movie_is_one_line(runs, capsys, tmp_path, argv, words):
    os.chdir(tmp_path)
    argv = [a.format(scene=runs["scene"]) for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(w in err for w in words), err
    assert not [p for p in os.listdir(tmp_path) if not p.startswith(".")]


def test_sweep_reports_progress_and_writes_a_summary_table_and_figure(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text('output_dir = "out"\nretries = 0\n[base]\nbox_x = 50.0\nbox_y = 50.0\n'
                     f'tau0 = 0.1\norbits = 0.5\noutput_every = {PERIOD / 32}\nseed = 1\n'
                     '[grid]\ntheta = [0.8, 1.0, 2.0]\n')
    assert cli.main(["sweep", str(sweep), "--workers", "2"]) == 0
    cap = capsys.readouterr()
    assert cap.out.strip().splitlines()[-1].endswith("summary.csv")
    # the bar's last state: every run done, none running or failed, nothing left
    assert "3/3 runs" in cap.err and "done 3, running 0, failed 0, left 0" in cap.err
    assert "summary.png" in cap.err
    with Image.open(tmp_path / "out" / "summary.png") as im:
        assert im.format == "PNG"
    rows = (tmp_path / "out" / "summary.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[0].startswith("theta,")
    # the cost: every run's CPU seconds in the table and its file, the workers named
    import csv
    with open(tmp_path / "out" / "summary.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    workers = {r["worker"] for r in table}
    assert all(w.startswith(f"{socket.gethostname()}/") for w in workers)
    assert 1 <= len(workers) <= 2
    for r in table:
        cpu = float(r["cpu_seconds"])
        assert 0 < cpu < 600 and float(r["wall_seconds"]) > 0
        assert io.read_run(tmp_path / "out" / r["file"]).attrs["cpu_seconds"] == cpu
    line = next(ln for ln in cap.err.splitlines() if "CPU-h in all" in ln)
    assert line.startswith("ringplug sweep: 3 runs, ") and "finished each: " in line
    # run again: nothing is recomputed; the cost and the workers are read from the files
    assert cli.main(["sweep", str(sweep), "--workers", "1", "--no-progress"]) == 0
    again = next(ln for ln in capsys.readouterr().err.splitlines() if "CPU-h in all" in ln)
    assert again == line
    with open(tmp_path / "out" / "summary.csv", newline="") as fh:
        assert {r["worker"] for r in csv.DictReader(fh)} == workers


def test_t2_snapshot_shows_the_ring_not_the_empty_box(tmp_path):
    # a T2 ring fills 300 of its 3000 r_p: the face-on view is cut to the ring's extent
    # (with a margin), the side-on view shares it, w_r and tau get time-series panels
    out = tmp_path / "t2.h5"
    ringplug.Patch(box="T2", N=120, orbits=0.5, output_every=PERIOD / 16, seed=4,
                   progress=False).run(out, progress=False)
    rec = io.read_run(out)
    fig = plots.snapshot_figure(rec)
    face = fig.axes[0]
    x0, x1 = face.get_xlim()
    x = np.asarray(rec.snapshots["x"])
    assert x0 <= x.min() and x1 >= x.max() and x1 - x0 < 400  # r_p = 1 m
    assert "3000 r_p wide" in face.get_title()
    titles = [a.get_title(loc="left") for a in plots.timeseries_figure(rec).axes]
    assert "w_r radial width" in titles and "tau optical depth" in titles
    import matplotlib.pyplot as plt

    plt.close("all")


def test_steady_summary_names_the_window_in_orbits(runs):
    # the same record, its summary marked steady from the 17th output on (a unit test of
    # the text; whether a run is steady is ringplug.diagnostics' business)
    rec = io.read_run(runs["scene"])
    t = np.asarray(rec.timeseries["t"])
    rec.summary = {**rec.summary, "steady": True, "t_steady": float(t[16]),
                   "steady_reason": "stationary"}
    text = report.format_summary(rec, "x.h5")
    assert f"from {t[16] / PERIOD:.3g} orbits" in text and "NOT" not in text
    assert f"means over {t[16] / PERIOD:.3g}-{t[-1] / PERIOD:.3g} orbits" in text
    d = report.summary_dict(rec)
    assert d["steady"]["window_start"] == t[16] and "advice" not in d["steady"]


def test_progress_bar_ends_at_its_total(tmp_path):
    # The bar's increments (steps x dt / period) summed in floating point passed the
    # total by an ulp on this 3-orbit scene, and tqdm warned "clamping frac to range".
    import warnings

    from tqdm import TqdmWarning

    with warnings.catch_warnings():
        warnings.simplefilter("error", TqdmWarning)
        ringplug.Patch(cli.DEFAULT_SCENE, orbits=3).run(progress=True)


# -- what a command-line user is told to type is a command line, with the file ---------

def test_a_run_stopped_by_an_error_says_how_to_continue_on_the_command_line(tmp_path, capsys):
    # Springs of 3 orbits cannot stop 2 mm/s impacts within a radius: a pair passes
    # through at t = 279 s.  The C message reached the user cut at REBOUND's 254
    # characters, and the advice named Patch.resume to a command-line user.
    cfg = tmp_path / "soft.toml"
    cfg.write_text(f"tau0 = 0.5\nbox_x = 60.0\nbox_y = 60.0\nseed = 3\n"
                   f"t_contact = {3 * PERIOD!r}\nv_disp0 = 2e-3\n")
    out = tmp_path / "soft run.h5"                 # a path the shell must have quoted
    capsys.readouterr()
    assert cli.main(["run", str(cfg), "-o", str(out), "--orbits", "1", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert ("passing through each other; contacts too soft for these impacts (shorten "
            "t_contact, raise k) or sim.dt too long;") in err
    assert f"resumes the run (ringplug run -o '{out}' --resume; with the same " in err
    assert "Patch.resume" not in err
    shown = _stdout(capsys, ["show", str(out)])
    assert "stopped by an error: " in shown and "sim.dt too long." in shown
    assert "resuming it with the same configuration meets the error again" in shown
    # one piece of advice, not two: line 1 said "--resume continues it"; the scene
    # gave the length reached (279 s) as the run's length
    first, scene = shown.splitlines()[:2]
    assert first.endswith("(not complete: stopped by the error below)")
    assert "continues it" not in shown
    reached = io.read_run(out).timeseries["t"][-1] / PERIOD
    assert scene.endswith(f", 1 orbit asked, {reached:.4g} orbits reached")


def test_show_of_an_unfinished_run_names_the_file_in_its_resume_command(tmp_path, capsys):
    out = tmp_path / "part.h5"
    ringplug.Patch(box_x=40.0, box_y=40.0, tau0=0.1, orbits=0.5).save(out)
    shown = _stdout(capsys, ["show", str(out)])
    assert f"(not complete: ringplug run -o {out} --resume continues it)" in shown
    assert shown.splitlines()[1].endswith(", 0.5 orbits asked, 0 orbits reached")
    assert f"(the run has not finished: ringplug run -o {out} --resume)" in shown


def test_version_is_its_own_first_line_then_the_threading(capsys) -> None:
    # argparse's own version action once folded both into one wrapped paragraph
    with pytest.raises(SystemExit) as exc:
        cli.build_parser().parse_args(["--version"])
    assert exc.value.code == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"ringplug {ringplug.__version__}"
    assert len(lines) == 2 and "OpenMP" in lines[1]


def test_a_resumed_runs_header_gives_the_cost_left_beside_the_whole_runs(tmp_path, capsys):
    # the header once gave the whole run's estimate for a resume that had 2 of 42 orbits left
    cfg = tmp_path / "s.toml"
    cfg.write_text("tau0 = 0.1\nbox_x = 40.0\nbox_y = 40.0\n")
    out = tmp_path / "s.h5"
    first = _stdout(capsys, ["run", str(cfg), "-o", str(out), "--orbits", "0.25",
                             "--no-progress"]).splitlines()[0]
    assert "to go of" not in first
    head = _stdout(capsys, ["run", "-o", str(out), "--resume", "--orbits", "0.5",
                            "--no-progress"]).splitlines()[0]
    m = re.search(r"0\.5 orbits \(~(\d+) s to go of (\d+) s, ~\d+ MB\)", head)
    assert m is not None, head
    assert int(m.group(1)) <= int(m.group(2)) and "resumed at t = 8067.5 s" in head


def test_the_cost_to_go_is_the_share_of_the_run_left() -> None:
    # the header test above runs a scene too small for its seconds to show the share
    p = ringplug.Patch(cli.DEFAULT_SCENE, progress=False)
    whole = p.estimate["cpu_seconds"]
    assert whole > 20  # the default scene's ~41 s: large enough for the share to show
    assert cli._cost_text(p, False) == cli._duration(whole)
    p.sim.t = 0.75 * p.t_run
    assert cli._cost_text(p, True) == \
        f"{cli._duration(0.25 * whole)} to go of {cli._duration(whole)}"
    p.sim.t = p.t_run
    assert cli._cost_text(p, True).startswith("0 s to go of ")
