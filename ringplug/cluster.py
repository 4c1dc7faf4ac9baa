"""Batch-queue Dask clusters for sweeps (SLURM, PBS, SGE, LSF, HTCondor) via dask-jobqueue.

A sweep runs on a `dask.distributed` cluster: a `LocalCluster` on this machine by
default, an existing scheduler given by its address, or a cluster of batch jobs that
`dask-jobqueue <https://jobqueue.dask.org>`_ submits for the sweep. The last is
described by a ``[cluster]`` table in the sweep file::

    [cluster]
    kind = "slurm"           # slurm, pbs, sge, lsf, htcondor, oar, moab
    jobs = 20                # batch jobs to request, one single-threaded worker each
    queue = "normal"         # every other key is the dask-jobqueue class's own
    account = "rings"
    memory = "2GB"
    walltime = "04:00:00"

``cores`` and ``processes`` default to 1 (ringplug's runs are single-threaded; one
run per worker). The cluster's scheduler runs in the process that runs the sweep
(a login node, or a job of its own); workers that die with their job are replaced
and their runs rescheduled, and a run resumes from its checkpoint.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["JOBQUEUE_KINDS", "ClusterSpec", "cluster_spec", "start_cluster"]

#: ``kind`` → dask-jobqueue class name
JOBQUEUE_KINDS = {
    "slurm": "SLURMCluster",
    "pbs": "PBSCluster",
    "sge": "SGECluster",
    "lsf": "LSFCluster",
    "htcondor": "HTCondorCluster",
    "oar": "OARCluster",
    "moab": "MoabCluster",
}


@dataclass(frozen=True)
class ClusterSpec:
    """A batch-queue cluster for a sweep.

    Attributes
    ----------
    kind : str
        A key of `JOBQUEUE_KINDS`.
    jobs : int
        Number of batch jobs (each one worker) to request (≥ 1).
    options : dict
        Keyword arguments of the dask-jobqueue class (``queue``, ``account``,
        ``memory``, ``walltime``, ``job_extra_directives``, ...).
    """

    kind: str
    jobs: int
    options: dict[str, Any] = field(default_factory=dict)


def _jobqueue():
    try:
        import dask_jobqueue
    except ImportError:
        raise ImportError(
            "a [cluster] table needs dask-jobqueue: pip install dask-jobqueue "
            "(or pip install 'ringplug[cluster]')"
        ) from None
    return dask_jobqueue


def _allowed_options(cls) -> set[str]:
    # The cluster class passes unknown keywords on to its job class, which passes them
    # on to dask-jobqueue's base Job: the keywords taken are those of the whole chain.
    allowed: set[str] = set()
    for klass in (cls, *cls.job_cls.__mro__):
        if "__init__" in vars(klass):
            allowed |= {p.name for p in inspect.signature(klass.__init__).parameters.values()
                        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    return allowed - {"self", "job_cls", "config_name"}


def cluster_spec(table: Mapping[str, Any]) -> ClusterSpec:
    """Read and check a sweep file's ``[cluster]`` table.

    Raises
    ------
    ValueError
        ``kind`` missing or unknown, ``jobs`` not an integer ≥ 1, or a key the
        dask-jobqueue class does not take.
    ImportError
        dask-jobqueue is not installed.
    """
    options = dict(table)
    kind = options.pop("kind", None)
    if kind not in JOBQUEUE_KINDS:
        raise ValueError(f"cluster.kind must be one of {', '.join(JOBQUEUE_KINDS)}, "
                         f"got {kind!r}")
    jobs = options.pop("jobs", None)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"cluster.jobs must be an integer >= 1, got {jobs!r}")
    cls = getattr(_jobqueue(), JOBQUEUE_KINDS[kind])
    unknown = sorted(set(options) - _allowed_options(cls))
    if unknown:
        raise ValueError(f"cluster: {', '.join(unknown)} not taken by dask-jobqueue's "
                         f"{cls.__name__}")
    options.setdefault("cores", 1)
    options.setdefault("processes", 1)
    return ClusterSpec(kind=kind, jobs=jobs, options=options)


def start_cluster(spec: ClusterSpec, *, submit: bool = True):
    """Create the dask-jobqueue cluster of ``spec`` and (with ``submit``) request its jobs.

    Parameters
    ----------
    spec : ClusterSpec
        The cluster.
    submit : bool
        Submit ``spec.jobs`` batch jobs (``cluster.scale(jobs=...)``); False only
        creates the cluster and its scheduler (to inspect ``cluster.job_script()``).

    Returns
    -------
    dask_jobqueue.JobQueueCluster
        The cluster; close it when the sweep is done.
    """
    cls = getattr(_jobqueue(), JOBQUEUE_KINDS[spec.kind])
    options = dict(spec.options)
    options.setdefault("scheduler_options", {"dashboard_address": ":0"})
    cluster = cls(**options)
    if submit:
        cluster.scale(jobs=spec.jobs)
    return cluster
