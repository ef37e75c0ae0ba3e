"""``python -m torchrl_warmstart.reproduce [budget=default|full]``: the paper in one command.

Runs both domains (``+exp=f1_cobyla``, ``+exp=nav_mppi``), every ablation and seed as
separate ``torchrl_warmstart.train`` jobs (``n_jobs`` at a time), then
:func:`torchrl_warmstart.report.build_report` over them. Per domain the seed-0 job of
``data_job_ablation`` runs first, alone, since it collects the expert data every other job
of the domain shares. Jobs run with ``resume=true``: rerunning the command skips finished
runs and continues interrupted ones. ``<out_dir>/reproduce.json`` records the config,
budget, versions, machine, and each job's command, status and wall time; each job's
output goes to ``<out_dir>/logs/``.

Example:
    python -m torchrl_warmstart.reproduce                 # default budget (fits 2 cores; docs/guide.md)
    python -m torchrl_warmstart.reproduce budget=full     # the paper's scale
    python -m torchrl_warmstart.reproduce dry_run=true    # list the jobs
    python -m torchrl_warmstart.reproduce launcher=submitit_slurm submitit.partition=cpu
                                                          # each job a SLURM job (.[slurm])
"""
from __future__ import annotations

if __name__ == "__main__":  # --help answers before the heavy imports (no torch for the help)
    from torchrl_warmstart.cli import exit_if_help

    exit_if_help("reproduce")

import json
import logging
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import hydra
from omegaconf import DictConfig, OmegaConf

from torchrl_warmstart.config.builders import ConfigError
from torchrl_warmstart.infra.executors import TaskExecutor, make_executor
from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.run_info import config_hash, run_metadata
from torchrl_warmstart.infra.run_dirs import cli_errors, report_output_dir

__all__ = ["Job", "LAUNCHERS", "plan_jobs", "run_jobs", "make_launcher", "reproduce", "main"]

log = get_logger(__name__)
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


@dataclass
class Job:
    """One training run of the reproduction."""

    domain: str
    ablation: str
    seed: int
    run_dir: str
    overrides: list[str]
    status: str = "pending"        # pending | done | failed
    returncode: int | None = None
    wall_s: float | None = None
    log_file: str | None = None
    first: bool = False  # runs alone before the domain's other jobs

    @property
    def name(self) -> str:
        return f"{self.domain}/{self.ablation}/seed{self.seed}"

    def command(self) -> list[str]:
        return [sys.executable, "-m", "torchrl_warmstart.train", f"+exp={self.domain}",
                f"ablation={self.ablation}", f"seed={self.seed}", "resume=true",
                "progress_bar=false", f"hydra.run.dir={self.run_dir}", *self.overrides]


def _check_names(kind: str, names: Sequence[str]) -> None:
    have = sorted(p.stem for p in (CONF_DIR / kind).glob("*.yaml"))
    bad = [n for n in names if n not in have]
    if bad:
        raise ConfigError(f"unknown {kind} {bad}: choose from {have} (conf/{kind}/*.yaml)")


def plan_jobs(cfg: dict[str, Any]) -> list[Job]:
    """The jobs of a reproduction config, in launch order (each domain's data job first).

    Examples:
        >>> jobs = plan_jobs({"out_dir": "r", "domains": ["nav_mppi"], "ablations": ["full", "no_rl"],
        ...                   "seeds": [0, 1], "data_job_ablation": "no_rl",
        ...                   "budget": {"overrides": {"nav_mppi": []}}, "extra_overrides": []})
        >>> [j.name for j in jobs][:2], jobs[0].first
        (['nav_mppi/no_rl/seed0', 'nav_mppi/full/seed0'], True)
    """
    domains, ablations = list(cfg["domains"]), list(cfg["ablations"])
    _check_names("exp", domains)
    _check_names("ablation", ablations)
    budget = cfg["budget"].get("overrides") or {}
    first_ab = cfg.get("data_job_ablation")
    jobs: list[Job] = []
    for domain in domains:
        ov = [str(o) for o in (budget.get(domain) or [])] + [str(o) for o in cfg.get("extra_overrides") or []]
        mine = [Job(domain, ab, int(s), str(Path(cfg["out_dir"]) / domain / ab / f"seed{s}"), ov)
                for ab in ablations for s in cfg["seeds"]]
        lead = [j for j in mine if j.ablation == first_ab and j.seed == int(cfg["seeds"][0])]
        for j in lead:
            j.first = True
        jobs += lead + [j for j in mine if j not in lead]
    return jobs


def _run_one(job: Job, log_dir: Path) -> Job:
    log_dir.mkdir(parents=True, exist_ok=True)
    job.log_file = str(log_dir / f"{job.domain}_{job.ablation}_seed{job.seed}.log")
    t0 = time.time()
    with open(job.log_file, "a") as fh:
        fh.write(f"\n# {time.strftime('%Y-%m-%d %H:%M:%S')}: {' '.join(job.command())}\n")
        fh.flush()
        proc = subprocess.run(job.command(), stdout=fh, stderr=subprocess.STDOUT,
                              cwd=Path(__file__).resolve().parents[1])
    job.returncode, job.wall_s = proc.returncode, time.time() - t0
    job.status = "done" if proc.returncode == 0 else "failed"
    return job


def run_jobs(jobs: list[Job], n_jobs: int, out_dir: Path, record: dict,
             progress_bar: bool = True, executor: TaskExecutor | None = None) -> list[Job]:
    """Runs ``jobs``: the ``first`` ones one by one, then the rest ``n_jobs`` at a time;
    rewrites ``reproduce.json`` after each. A failed job is recorded and the rest go on.

    With an ``executor`` (e.g. submitit on SLURM, see :mod:`torchrl_warmstart.infra.executors`)
    each job runs as one of its tasks instead of a subprocess of this process."""
    from tqdm.auto import tqdm

    log_dir = out_dir / "logs"

    def save() -> None:
        record["jobs"] = [asdict(j) for j in jobs]
        atomic_write(out_dir / "reproduce.json",
                     lambda p: p.write_text(json.dumps(record, indent=2, default=str)))

    bar = tqdm(total=len(jobs), desc="reproduce", unit="run", disable=not progress_bar)

    def finished(job: Job) -> None:
        bar.update(1)
        bar.set_postfix_str(f"{job.name} {job.status} ({(job.wall_s or 0) / 60:.1f} min)")
        log.info("%s: %s in %.1f min (log %s)", job.name, job.status, (job.wall_s or 0) / 60,
                 job.log_file)
        save()

    save()
    if executor is not None:
        index = {j.name: i for i, j in enumerate(jobs)}

        def handed_back(job: Job) -> None:  # the task ran on a copy of the job
            jobs[index[job.name]] = job
            finished(job)

        for job in [j for j in jobs if j.first]:
            for done in executor.map_unordered(_run_one, [(job, log_dir)]):
                handed_back(done)
        for done in executor.map_unordered(_run_one, [(j, log_dir) for j in jobs
                                                      if not j.first]):
            handed_back(done)
        bar.close()
        return jobs
    for job in [j for j in jobs if j.first]:
        finished(_run_one(job, log_dir))
    rest = [j for j in jobs if not j.first]
    with ThreadPoolExecutor(max_workers=max(1, int(n_jobs))) as pool:
        for fut in as_completed([pool.submit(_run_one, j, log_dir) for j in rest]):
            finished(fut.result())
    bar.close()
    return jobs


#: ``launcher`` values and the submitit cluster each one hands the jobs to
LAUNCHERS = {"local": None, "submitit_local": "local", "submitit_slurm": "slurm"}


def make_launcher(c: dict[str, Any]) -> TaskExecutor | None:
    """The executor of ``launcher`` (None: subprocesses of this process).

    Examples:
        >>> make_launcher({"launcher": "local"}) is None
        True
    """
    name = c.get("launcher", "local")
    if name not in LAUNCHERS:
        raise ConfigError(f"launcher={name!r}; choose one of {sorted(LAUNCHERS)}")
    if LAUNCHERS[name] is None:
        return None
    opts = dict(c.get("submitit") or {})
    opts["cluster"] = LAUNCHERS[name]
    return make_executor("submitit", max(1, int(c["n_jobs"])), submitit=opts,
                         default_folder=Path(c["out_dir"]) / "submitit")


def reproduce(cfg: DictConfig | dict) -> dict:
    """Plans, runs and reports a reproduction; returns the ``reproduce.json`` record."""
    c = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    out_dir = Path(c["out_dir"])
    jobs = plan_jobs(c)
    if c.get("launcher", "local") not in LAUNCHERS:
        raise ConfigError(f"launcher={c.get('launcher')!r}; choose one of {sorted(LAUNCHERS)}")
    if c.get("dry_run"):
        for j in jobs:
            log.info("%s%s", "[first] " if j.first else "", " ".join(j.command()[1:]))
        return {"jobs": [asdict(j) for j in jobs]}
    out_dir.mkdir(parents=True, exist_ok=True)
    record = {"config": c, "config_hash": config_hash(c), "meta": run_metadata(c),
              "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    t0 = time.time()
    launcher = make_launcher(c)
    try:
        run_jobs(jobs, int(c["n_jobs"]), out_dir, record,
                 progress_bar=bool(c.get("progress_bar", True)), executor=launcher)
    finally:
        if launcher is not None:
            launcher.close()
    record["jobs_wall_s"] = time.time() - t0
    failed = [j.name for j in jobs if j.status != "done"]
    if failed:
        log.warning("%d job(s) failed: %s (see %s/logs; rerun the same command to resume)",
                    len(failed), failed, out_dir)
    if c.get("report", True):
        from torchrl_warmstart.report import build_report

        rep = build_report([j.run_dir for j in jobs], out_dir / "report")
        record["report"] = str(out_dir / "report" / "report.md")
        record["report_notes"] = rep["notes"]
        log.info("report: %s", out_dir / "report" / "report.md")
    record["finished_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    record["total_wall_s"] = time.time() - t0
    record["jobs"] = [asdict(j) for j in jobs]
    atomic_write(out_dir / "reproduce.json",
                 lambda p: p.write_text(json.dumps(record, indent=2, default=str)))
    return record


@hydra.main(config_path="../conf", config_name="reproduce", version_base="1.3")
@cli_errors
def main(cfg: DictConfig) -> None:
    """Hydra entry point."""
    logging.getLogger("torchrl_warmstart").setLevel(logging.INFO)
    rec = reproduce(cfg)
    report_output_dir(cfg.out_dir)
    if any(j["status"] == "failed" for j in rec.get("jobs", [])):
        sys.exit(1)


if __name__ == "__main__":
    main()
