"""The grid: methods × envs × seeds expanded into jobs and run on an executor — inline, local processes, or Ray.

Two phases. First the shared work, one task per env (expert training, demonstrations), so that no two jobs
train the same expert. Then every job (the Expert and Random rows included), each a plain function call
(`execute`) that rebuilds its inputs from the results dir: any executor runs it the same way and gets the same
numbers. Jobs already finished are skipped by `bench.run.pipeline`; a rerun after a kill redoes only partial ones.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Literal

from bench.core.config import Budget
from bench.core.cpu import configure
from bench.core.errors import BenchError
from bench.core.store import RunPath
from bench.run.inputs import Job, prepare
from bench.run.keys import REFERENCE_ROWS, Stages, learns_reward, method_config
from bench.run.pipeline import StageHook, run_job, run_reference
from bench.run.record import RunRecord

log = logging.getLogger(__name__)

Executor = Literal["inline", "process", "ray"]


@dataclass(frozen=True)
class GridSpec:
    """Everything a worker needs to run any job of the grid (plain data: picklable for processes and Ray)."""

    budget: Budget
    results: Path
    demos_file: Path | None = None
    threads: int = 1
    """Torch threads per worker: workers × threads should not exceed the cores (OpenMP spins otherwise)."""
    stages: Stages = "all"


def methods_for(methods: list[str], stages: Stages) -> list[str]:
    """The methods a grid runs: all of them, or for a reward-only grid those that learn a reward (the only ones
    it can diagnose); an error where none is left."""
    if stages == "all":
        return methods
    kept = [m for m in methods if learns_reward(m)]
    if not kept:
        raise BenchError("--stages reward: none of these methods learns a reward")
    return kept


def expand(methods: list[str], envs: list[str], seeds: list[int], references: bool = True) -> list[Job]:
    """Env-major, then seed, then the reference rows (unless left out) and methods in the order given."""
    rows = (*REFERENCE_ROWS, *methods) if references else tuple(methods)
    return [Job(m, e, s) for e in envs for s in seeds for m in rows]


def prepare_env(env_id: str, grid: GridSpec) -> str:
    """Phase 1: train the expert and collect demonstrations for one env (cached for phase 2)."""
    configure(grid.threads)
    prepare(env_id, grid.budget, grid.results, grid.demos_file)
    return env_id


def execute(job: Job, grid: GridSpec, on_stage: StageHook | None = None) -> RunRecord:
    """Phase 2: one job; returns its record. `on_stage` (inline only) receives the job's stage progress."""
    configure(grid.threads)
    inputs = prepare(job.env_id, grid.budget, grid.results, grid.demos_file)
    if job.method in REFERENCE_ROWS:
        return run_reference(job.method, job.env_id, job.seed, inputs, grid.results)
    return run_job(job, inputs, grid.results, on_stage=on_stage or (lambda *a: None), stages=grid.stages)


def _inline(fn: Callable, items: Iterable, grid: GridSpec, workers: int, address: str | None):
    for item in items:
        yield fn(item, grid)


def _processes(fn: Callable, items: Iterable, grid: GridSpec, workers: int, address: str | None):
    # spawn, not fork: torch and OpenMP state do not survive a fork safely.
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(fn, item, grid) for item in items]
        for fut in as_completed(futures):
            yield fut.result()


def ray_init(workers: int, address: str | None) -> None:
    """A local cluster (num_cpus = workers, no dashboard, loopback only) or an existing one at `address`."""
    try:
        import ray
    except ImportError:
        raise BenchError("--executor ray needs Ray: pip install 'irl-bench[ray]' (ray==2.60.0)") from None
    if ray.is_initialized():
        return
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        # Ray 2.60 writes ~/.ray/auth_token for token auth unless told not to; a loopback-only local cluster
        # needs no token. An existing cluster keeps whatever auth it was started with.
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")
        ray.init(num_cpus=workers, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)


def _ray(fn: Callable, items: Iterable, grid: GridSpec, workers: int, address: str | None):
    import ray

    ray_init(workers, address)
    remote = ray.remote(num_cpus=1)(fn)
    pending = [remote.remote(item, grid) for item in items]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])


EXECUTORS = {"inline": _inline, "process": _processes, "ray": _ray}


@dataclass(frozen=True)
class Grid:
    """What to run: methods × envs × seeds at one budget, into one results directory (with the user's
    demonstrations for a one-env grid), all stages or reward learning only."""

    methods: list[str]
    envs: list[str]
    seeds: list[int]
    budget: Budget
    results: Path
    demos_file: Path | None = None
    stages: Stages = "all"


@dataclass(frozen=True)
class Execution:
    """How to run it: the executor, its workers (and Ray cluster), torch threads per worker (0: the cores over the
    workers, or torch's own choice inline)."""

    executor: Executor = "inline"
    workers: int = 1
    ray_address: str | None = None
    threads: int = 0


@dataclass(frozen=True)
class Hooks:
    """Who hears of it: each finished record, each phase (name, number of tasks), the inline job's stage."""

    on_record: Callable[[RunRecord], Any] | None = None
    on_phase: Callable[[str, int], Any] | None = None
    on_stage: StageHook | None = None


def run_grid(grid: Grid, execution: Execution = Execution(), hooks: Hooks = Hooks()) -> list[RunRecord]:
    """Run every job; records come back in completion order (sorted into grid order at the end). With
    `stages="reward"` only reward learning and its diagnostics run, and the Expert and Random rows are left out."""
    executor, workers, threads = execution.executor, execution.workers, execution.threads
    if executor not in EXECUTORS:
        raise BenchError(f"unknown executor '{executor}' (choose from {', '.join(EXECUTORS)})")
    if workers < 1:
        raise BenchError(f"--workers must be at least 1, got {workers}")
    if threads <= 0:
        threads = max(1, (os.cpu_count() or 1) // workers) if executor != "inline" else 0
    methods = methods_for(grid.methods, grid.stages)
    for env_id in grid.envs:  # every method config builds (a bad --set value fails here, before anything is written)
        for m in methods:
            method_config(m, grid.budget.for_env(env_id))
    spec = GridSpec(grid.budget, grid.results, grid.demos_file, threads, grid.stages)
    run = functools.partial(EXECUTORS[executor], workers=workers, address=execution.ray_address)
    if hooks.on_phase:
        hooks.on_phase("experts and demonstrations", len(grid.envs))
    for env_id in run(prepare_env, grid.envs, spec):
        log.info("prepared %s", env_id)
    jobs = expand(methods, grid.envs, grid.seeds, references=grid.stages == "all")
    if hooks.on_phase:
        hooks.on_phase("runs", len(jobs))
    records = []
    on_stage = hooks.on_stage
    job_fn = functools.partial(execute, on_stage=on_stage) if executor == "inline" and on_stage else execute
    for record in run(job_fn, jobs, spec):
        records.append(record)
        if hooks.on_record:
            hooks.on_record(record)
    order = {(j.method, j.env_id, j.seed): i for i, j in enumerate(jobs)}
    return sorted(records, key=lambda r: order.get((r.method, r.env, r.seed), len(order)))


@dataclass(frozen=True)
class ExpectedWall:
    seconds: float
    this_machine: bool
    """From runs whose every attempt ran on this kind of machine (`store.cpu_name`), not from all of them."""


def same_key_wall(run: Path, machine: str | None = None) -> ExpectedWall | None:
    """A job's expected wall: the median wall (every stage and attempt: `Cost.wall_s`) of the finished runs of its
    run key at other seeds (`run`: the job's directory; a key is a method × env × budget × protocol at one set of
    settings), None where none has finished. Where some of them ran every attempt on `machine` only those count:
    one kind of CPU runs the same job several times faster than another. Walls are the machines' as they ran
    (threads, runs beside them), not a benchmark."""
    import numpy as np

    key = RunPath.parse(run.relative_to(run.parents[4])).key
    walls, here = [], []
    for path in run.parent.glob(f"seed*-{key}/record.json"):
        try:
            rec = RunRecord.load(path.parent)
        except ValueError:  # a record that no longer reads says nothing of this key's wall
            continue
        walls.append(rec.cost.wall_s)
        if machine is not None and rec.attempts and all(a.cpu == machine for a in rec.attempts):
            here.append(rec.cost.wall_s)
    if not walls:
        return None
    return ExpectedWall(float(np.median(here or walls)), bool(here))


@dataclass(frozen=True)
class PlannedJob:
    """One row of `--dry-run`: a job, its stages and their work, whether it is finished, partial (a rerun continues
    its checkpoints) or to run ("–" without a results directory), and for a job not finished its expected wall
    (`same_key_wall`; None where no run of its key has finished)."""

    job: str
    stage: str
    work: str
    status: str
    expected: ExpectedWall | None = None

    @property
    def waiting(self) -> bool:
        return self.status in ("to run", "partial")


def estimate(methods: list[str], envs: list[str], seeds: list[int], budget: Budget, results: Path | None = None,
             stages: Stages = "all") -> list[PlannedJob]:
    """What `--dry-run` prints: per job, the work of each stage in env steps / training steps, and with `results`
    its status and, where not finished, its expected wall from the finished runs of its run key at other seeds
    (`same_key_wall`, on this machine's kind of CPU where there are such runs)."""
    from bench.core.envs import get_spec
    from bench.core.store import cpu_name
    from bench.run.inputs import peek
    from bench.run.keys import job_out_dir, run_status
    from bench.stages.experts import expert_key
    from methods import get_method

    methods = methods_for(methods, stages)

    machine = cpu_name() if results is not None else None

    def progress(job: Job, inputs) -> tuple[str, ExpectedWall | None]:
        """The job's status and, where it is not finished, its expected wall: one look at its run directory."""
        if results is None:
            return "–", None
        if inputs is None:  # no expert or demonstrations yet: no run key to look up
            return "to run", None
        out = job_out_dir(job, inputs, results, stages)
        status = run_status(out)
        return status, None if status == "finished" else same_key_wall(out, machine)

    rows: list[PlannedJob] = []
    for env_id in envs:
        spec, b = get_spec(env_id), budget.for_env(env_id)
        key = expert_key(spec, b)
        inputs = peek(env_id, budget, results) if results is not None else None
        trained = results is not None and (key.dir(results) / "model.zip").exists()
        rows.append(PlannedJob(f"expert {env_id}", "expert training (shared)",
                               f"{key.timesteps:,} env steps ({key.algo.algo})",
                               "finished" if trained else "partial"
                               if results is not None and (key.dir(results) / "checkpoint").exists() else "to run"))
        for seed in seeds:
            if stages == "all":
                for row in REFERENCE_ROWS:
                    rows.append(PlannedJob(f"{row} {env_id} seed {seed}", "eval",
                                           f"{b.eval_episodes or spec.eval_episodes} episodes",
                                           *progress(Job(row, env_id, seed), inputs)))
            for m in methods:
                method = get_method(m)
                cfg = method_config(m, b, method=method)
                steps = [getattr(cfg, a) * getattr(cfg, f"steps_per_epoch_{a[7:]}") for a in
                         ("epochs_stage1", "epochs_stage2") if hasattr(cfg, a)]
                learn = (f"{sum(steps):,} gradient steps" if steps else
                         f"{cfg.steps:,} gradient steps" if hasattr(cfg, "steps") else  # IQ-Learn's offline steps
                         f"{getattr(cfg, 'total_timesteps', 0):,} env steps" if hasattr(cfg, "total_timesteps")
                         else f"{getattr(cfg, 'epochs', getattr(cfg, 'n_epochs', 0))} epochs"
                         if hasattr(cfg, "epochs") or hasattr(cfg, "n_epochs") else "nothing to learn")
                rl_algo = b.rl_for(spec)
                rl = (f"{rl_algo.timesteps:,} env steps ({rl_algo.algo})"
                      if method.returns == "reward" else "–")
                whole = stages == "all"
                rows.append(PlannedJob(f"{m} {env_id} seed {seed}",
                                       "learn / RL / eval" if whole else "learn (reward only: no RL, no eval)",
                                       f"{learn} / {rl} / {b.eval_episodes or spec.eval_episodes} episodes"
                                       if whole else learn,
                                       *progress(Job(m, env_id, seed), inputs)))
    return rows
