"""Batch-queue clusters for sweeps: the [cluster] table is read, the cluster object made.

No batch system runs here, so jobs are not submitted: the test checks that the
configuration reaches dask-jobqueue (its generated job script) and that bad tables are
refused with one clear message.
"""

from __future__ import annotations

import pytest

from ringplug.cluster import cluster_spec, start_cluster

pytest.importorskip("dask_jobqueue")


def test_slurm_table_becomes_a_slurm_cluster_with_those_directives() -> None:
    spec = cluster_spec({"kind": "slurm", "jobs": 20, "queue": "short", "account": "rings",
                         "memory": "2GB", "walltime": "04:00:00"})
    assert spec.jobs == 20 and spec.options["cores"] == 1
    cluster = start_cluster(spec, submit=False)
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    for line in ("#SBATCH -p short", "#SBATCH -A rings", "#SBATCH --cpus-per-task=1",
                 "#SBATCH -t 04:00:00", "--nthreads 1"):
        assert line in script, script
    assert "distributed.cli.dask_worker" in script


def test_pbs_table_becomes_a_pbs_cluster() -> None:
    cluster = start_cluster(cluster_spec({"kind": "pbs", "jobs": 2, "queue": "workq",
                                          "memory": "4GB", "walltime": "01:00:00"}),
                            submit=False)
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert "#PBS -q workq" in script and "walltime=01:00:00" in script


@pytest.mark.parametrize("table, match", [
    ({"jobs": 2}, "cluster.kind must be one of"),
    ({"kind": "kubernetes", "jobs": 2}, "cluster.kind must be one of"),
    ({"kind": "slurm"}, "cluster.jobs must be an integer >= 1"),
    ({"kind": "slurm", "jobs": 0}, "cluster.jobs must be an integer >= 1"),
    ({"kind": "slurm", "jobs": True}, "cluster.jobs must be an integer >= 1"),
    ({"kind": "slurm", "jobs": 2, "quue": "short"}, "quue not taken by dask-jobqueue"),
])
def test_bad_cluster_tables_are_refused(table, match) -> None:
    with pytest.raises(ValueError, match=match):
        cluster_spec(table)


def test_sweep_file_cluster_table_is_read_and_checked(tmp_path) -> None:
    from ringplug.sweep import load_sweep

    path = tmp_path / "s.toml"
    path.write_text('[base]\norbits = 1.0\n[grid]\ntheta = [0.5, 2.0]\n'
                    '[cluster]\nkind = "slurm"\njobs = 4\nwalltime = "02:00:00"\n')
    spec = load_sweep(path)
    assert spec.cluster.kind == "slurm" and spec.cluster.jobs == 4
    assert spec.cluster.options["walltime"] == "02:00:00"
    path.write_text('[grid]\ntheta = [0.5]\n[cluster]\nkind = "slurm"\njobs = -1\n')
    with pytest.raises(ValueError, match="cluster.jobs"):
        load_sweep(path)
    path.write_text('cluster = 3\n[grid]\ntheta = [0.5]\n')
    with pytest.raises(TypeError, match="cluster must be a table"):
        load_sweep(path)
