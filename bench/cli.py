"""The `bench` command line. Bad input: one line on stderr, exit code 2, nothing already written touched."""

from __future__ import annotations

import dataclasses
import errno
import functools
import logging
import os
import sys
import tempfile
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.logging import RichHandler
from rich.table import Table

from bench.core.errors import BenchError, comma_list

if TYPE_CHECKING:
    from bench.run.record import RunRecord
    from bench.run.runner import PlannedJob

F = TypeVar("F", bound=Callable[..., Any])

app = typer.Typer(
    add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
    help="Benchmark harness for imitation and inverse RL (SOLO-IRL, LogReg-IRL, BC, RED, GAIL, AIRL).",
)
experts_app = typer.Typer(no_args_is_help=True, help="Train, evaluate and list experts.")
app.add_typer(experts_app, name="experts")
# Not a terminal (CI, a log file): wide enough that tables do not fold.
console = Console(width=None if sys.stdout.isatty() else 160)
err = Console(stderr=True)

Results = Annotated[Path, typer.Option("--results", help="Results directory.", envvar="BENCH_RESULTS")]
BudgetOpt = Annotated[str, typer.Option("--budget", help="smoke, quick or paper.")]
ConfigOpt = Annotated[Path | None, typer.Option("--config", help="TOML file overriding budget fields.")]
ProtocolOpt = Annotated[
    str | None,
    typer.Option("--protocol", help="paper (episodes end on failure) or fixed (full horizon, no termination); "
                 "default: the budget's."),
]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Override one field: key=value (repeatable).")]


def quiet() -> bool:
    """Plain output without progress bars in CI or when stdout is not a terminal."""
    return os.environ.get("CI", "").lower() in ("1", "true", "yes") or not sys.stdout.isatty()


def guarded(fn: F) -> F:
    """Turn a BenchError into one line on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except BenchError as e:
            print(f"bench: error: {e}", file=sys.stderr)
            raise typer.Exit(2) from None
        except KeyboardInterrupt:
            # checkpoints and records are written whole (store.atomic_write): a rerun continues from them
            print("bench: interrupted; rerun the same command to resume", file=sys.stderr)
            raise typer.Exit(130) from None
        except OSError as e:
            # files are written whole or not at all (store.atomic_write): what finished before is intact
            if e.errno in (errno.ENOSPC, errno.EDQUOT):
                print(f"bench: error: no space left to write {e.filename or 'the results'}; nothing half-written "
                      "was kept: free space and rerun (finished work is not redone)", file=sys.stderr)
            elif e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
                print(f"bench: error: cannot write {e.filename or 'the results'}: {e.strerror}; nothing half-written "
                      "was kept: make it writable and rerun (finished work is not redone)", file=sys.stderr)
            else:
                raise
            raise typer.Exit(2) from None

    return wrapper  # type: ignore[return-value]


def _expected_wall(rows: list[PlannedJob]) -> str:
    """The dry-run's last line: the jobs not finished, in hours run one after another by the finished runs of each
    one's run key at other seeds (`runner.same_key_wall`: those made on this kind of machine where there are any),
    how many rest on this machine's runs, and how many have no such run to go by."""
    from bench.core.store import cpu_name

    waiting = [row for row in rows if row.waiting]
    known = [row.expected for row in waiting if row.expected is not None]
    here = sum(wall.this_machine for wall in known)
    return (f"expected wall of the {len(waiting)} jobs not finished: "
            f"{sum(wall.seconds for wall in known) / 3600:.1f} h run after run (each the median wall of the "
            "finished runs of its run key at other seeds, as they ran: threads and runs beside them included; a "
            f"partial job needs less); {here} of {len(known)} from runs on this kind of machine ({cpu_name()}), the "
            f"others from runs on other machines; {len(waiting) - len(known)} with no finished run to go by")


def _plan_line(rows: list[PlannedJob]) -> str:
    """Before a run: how many of its jobs are left and their expected wall, or that none is."""
    waiting = [row for row in rows if row.waiting]
    if not waiting:
        return f"all {len(rows)} jobs finished: nothing to run (the records are reused)"
    return f"{len(waiting)} of {len(rows)} jobs to run; {_expected_wall(rows)}"


def _budget(name: str, config: Path | None, sets: list[str] | None, protocol: str | None = None):
    from bench.core.config import deep_merge, load_budget, parse_set, read_toml

    overrides: dict[str, Any] = read_toml(config) if config else {}
    overrides = deep_merge(overrides, parse_set(sets or []))
    if protocol is not None:
        overrides["protocol"] = protocol
    budget = load_budget(name, overrides)
    _check_names(overrides, config or "--set")
    return budget


def _check_names(overrides: dict[str, Any], where: Any) -> None:
    """The methods, envs and RL algorithms an override names exist, and each RL hyperparameter is one the
    algorithm takes (a misspelt name would otherwise be ignored, or fail after hours of reward learning)."""
    from bench.core.agents import check_hyperparams
    from bench.core.envs import get_spec
    from methods import get_method

    env_tables = [t for t in (overrides.get("envs") or {}).values() if isinstance(t, dict)]
    by_protocol = [t for e in env_tables for t in (e.get("protocols") or {}).values() if isinstance(t, dict)]
    tables = [overrides, *env_tables, *by_protocol]
    for env_id in overrides.get("envs") or {}:
        get_spec(env_id)
    for table in tables:
        for method in table.get("methods") or {}:
            get_method(method)
        for algo, hp in (table.get("rl_hyperparams") or {}).items():
            if isinstance(hp, dict):
                check_hyperparams(algo, hp, f"{where}: rl_hyperparams")


def _writable(results: Path) -> Path:
    """The results directory, created if missing; one clear line if it cannot be (before any work starts)."""
    try:
        results.mkdir(parents=True, exist_ok=True)
        # a probe of its own: two runs started together on one results directory must not unlink each other's
        fd, probe = tempfile.mkstemp(prefix=".write-check-", dir=results)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise BenchError(f"results directory {results} cannot be written: {e.strerror or e}") from None
    return results


SEED_LIMIT = 2**31
"""Seeds below this: numpy's and gymnasium's seeds must be below 2**32, and each run derives its streams from its
seed plus offsets (`bench.core.seeding`)."""


def _demos_n(arg: str) -> int:
    try:
        n = int(arg)
    except ValueError:
        raise BenchError(f"--demos-n expects a whole number of episodes, got '{arg}'") from None
    if n < 1:
        raise BenchError(f"--demos-n expects at least 1 episode, got {n}")
    return n


def _seeds(arg: str) -> list[int]:
    try:
        seeds = [int(s) for s in comma_list(arg, "--seeds")]
    except ValueError:
        raise BenchError(f"--seeds expects comma-separated integers, got '{arg}'") from None
    if not seeds or any(s < 0 or s >= SEED_LIMIT for s in seeds):
        raise BenchError(f"--seeds expects integers from 0 to {SEED_LIMIT - 1:,}, got '{arg}'")
    if len(set(seeds)) != len(seeds):
        raise BenchError(f"--seeds lists a seed twice: '{arg}' (each seed is one run)")
    return seeds


if quiet():
    os.environ.setdefault("TQDM_DISABLE", "1")  # imitation's per-round bars; tqdm reads this when imported


@app.callback()
def _setup(
    verbose: Annotated[bool, typer.Option("--verbose", "-v")] = False,
    threads: Annotated[
        int, typer.Option(envvar="BENCH_THREADS", help="Torch CPU threads per job (default 1, which cannot "
                          "oversubscribe a machine shared with other jobs; 0: all cores, for one job alone).")
    ] = 1,
) -> None:
    from bench.core.cpu import configure
    from bench.core.store import attempt

    if threads < 0:
        print(f"bench: error: --threads (BENCH_THREADS) must be ≥ 0 (0: all cores), got {threads}", file=sys.stderr)
        raise typer.Exit(2)
    configure(threads)
    attempt()  # the commit and dirty flag of the code this process imported, read now
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(message)s",
        handlers=[RichHandler(console=err, show_path=False)],
    )


@app.command("list")
@guarded
def list_methods() -> None:
    """Every registered method and what it needs."""
    from methods import available
    from methods.base import NEEDS

    table = Table("method", "needs", "description")
    for name, cls in available().items():
        table.add_row(name, ", ".join(NEEDS[n] for n in sorted(cls.needs)), cls.description)
    console.print(table)


@app.command()
@guarded
def run(
    methods: Annotated[str, typer.Option(help="'all' or comma-separated method names.")] = "all",
    envs: Annotated[str, typer.Option(help="'all' or comma-separated gymnasium ids.")] = "all",
    seeds: Annotated[str, typer.Option(help="Comma-separated seeds.")] = "0",
    budget: BudgetOpt = "quick",
    protocol: ProtocolOpt = None,
    results: Results = Path("results"),
    demos: Annotated[Path | None, typer.Option(help="User demonstrations (.npz) instead of the expert's.")] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    executor: Annotated[str, typer.Option(help="inline, process or ray.")] = "inline",
    workers: Annotated[int, typer.Option(help="Parallel jobs (process / ray executors).")] = 1,
    ray_address: Annotated[str | None, typer.Option(help="An existing Ray cluster (default: a local one).")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Print the jobs and their work per stage; run none.")]
    = False,
    stages: Annotated[str, typer.Option(help="all, or reward: reward learning and its diagnostics only (no RL, "
                                              "no evaluation; kept out of Table 1).")] = "all",
    demos_n: Annotated[str | None, typer.Option(help="Give each method only the first N demonstration episodes "
                                                     "(the demo-count axis; default: all).")] = None,
) -> None:
    """Run methods × envs × seeds: expert → demos → method → evaluation → a record under results/runs/."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from bench.core.envs import resolve_envs
    from bench.run.runner import Execution, Grid, Hooks, estimate, run_grid
    from methods import resolve_methods

    b = _budget(budget, config, [*(set_ or []), *([f"demos_n={_demos_n(demos_n)}"] if demos_n is not None else [])],
                protocol)
    method_names, env_ids, seed_list = resolve_methods(methods), resolve_envs(envs), _seeds(seeds)
    if stages not in ("all", "reward"):
        raise BenchError(f"--stages must be all or reward, got '{stages}'")

    if demos is not None and len(env_ids) != 1:
        raise BenchError("--demos gives demonstrations for one env: pass exactly one --envs id")
    if not dry_run:
        _writable(results)
    if dry_run:
        table = Table("job", "stages", "work", "status", "expected wall")
        rows = estimate(method_names, env_ids, seed_list, b, results, stages)
        for row in rows:
            wall = row.expected
            table.add_row(row.job, row.stage, row.work, row.status, "" if wall is None else
                          f"{wall.seconds / 3600:.2f} h" + ("" if wall.this_machine else " (other CPUs)"))
        console.print(table)
        counts = Counter(row.status for row in rows)
        console.print(", ".join(f"{n} {status}" for status, n in sorted(counts.items())))
        console.print(_expected_wall(rows))
        return

    if demos is None:  # what is left, before any of it starts (user demonstrations have no committed inputs)
        console.print(_plan_line(estimate(method_names, env_ids, seed_list, b, results, stages)))
    grid = Grid(method_names, env_ids, seed_list, b, results, demos, stages)
    execution = Execution(executor, workers, ray_address)
    if quiet():
        run_grid(grid, execution, Hooks(on_record=lambda r: console.print(summary_line(r)),
                                        on_phase=lambda name, n: console.print(f"-- {name}: {n}")))
        return
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("ETA"), TimeRemainingColumn())
    with Progress(*columns, console=console) as progress:
        tasks: dict[str, int] = {}

        def phase(name: str, total: int) -> None:
            for t in tasks.values():
                progress.update(t, completed=progress.tasks[t].total)
            tasks[name] = progress.add_task(name, total=total)

        def record(rec: RunRecord) -> None:
            progress.console.print(summary_line(rec))
            progress.advance(tasks["runs"])

        stage = progress.add_task("stage", total=None, visible=False)

        def on_stage(name: str, total: int | None, done: int) -> None:  # the running job's stage (inline)
            # A stage without a step count (learning, evaluation) shows as 0/1 until the next stage starts.
            progress.update(stage, description=f"  {name}", total=total or 1, completed=done, visible=True)

        run_grid(grid, execution, Hooks(on_record=record, on_phase=phase, on_stage=on_stage))


def summary_line(rec: RunRecord) -> str:
    """A finished run in one line: its score, or a reward-only run's AUCs (r̃'s "–" where stage 2 never ran)."""
    head = f"{rec.method:>13} {rec.env:<18} seed {rec.seed}: "
    if rec.eval is None:
        d = rec.diagnostics
        r_auc = "– (stage 1 only)" if rec.stage1_only else _num(d.auc_reward_expert_vs_random)
        return head + f"reward only, AUC r̃ {r_auc}, AUC f {_num(d.auc_f_expert_vs_random)}"
    line = head + f"{rec.eval.mean:9.2f} ± {rec.eval.std:7.2f} over {rec.eval.n_episodes} episodes"
    if rec.eval.survival_paid is not None:  # standing still for the whole episode scores ~1000 on Hopper/Walker2d
        from bench.report.measures import beyond_survival

        line += f", {beyond_survival(rec):.2f} of it beyond the healthy bonus"
    return line


def _num(x: float | None) -> str:
    return "–" if x is None else f"{x:.3f}"


PARAM_ALIASES = {"noise.std": "noise_std"}


@app.command()
@guarded
def sweep(
    method: Annotated[str, typer.Option(help="Method name.")],
    env: Annotated[str, typer.Option(help="Gymnasium id.")],
    param: Annotated[str, typer.Option(help="field=v1,v2,... (e.g. noise.std=1e-3,1e-2,1e-1,1).")],
    seeds: Annotated[str, typer.Option(help="Comma-separated seeds.")] = "0",
    budget: BudgetOpt = "quick",
    protocol: ProtocolOpt = None,
    results: Results = Path("results"),
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Run one method on one env over values of one config field (Fig. 8: noise.std), through the runner."""
    from bench.run.inputs import Job, prepare
    from bench.run.pipeline import run_job
    from methods import get_method, resolve_methods

    resolve_methods(method)
    name, sep, raw = param.partition("=")
    if not sep:
        raise BenchError(f"--param expects field=v1,v2,..., got '{param}'")
    field = PARAM_ALIASES.get(name.strip(), name.strip())
    fields = {f.name for f in dataclasses.fields(get_method(method).config_cls)}
    if field not in fields:
        raise BenchError(f"method '{method}' has no config field '{name}' (fields: {', '.join(sorted(fields))})")
    try:
        values = [float(v) for v in comma_list(raw, "--param")]
    except ValueError:
        raise BenchError(f"--param values must be numbers, got '{raw}'") from None
    seed_list = _seeds(seeds)
    inputs = prepare(env, _budget(budget, config, set_, protocol), _writable(results))
    for value in values:
        for seed in seed_list:
            rec = run_job(Job(method, env, seed), inputs, results, sweep={"param": field, "value": value})
            console.print(f"{method} {env} {field}={value:g} seed {seed}: {rec.score:.2f}")


@app.command("rl-length")
@guarded
def rl_length(
    run: Annotated[Path, typer.Argument(help="A finished run's directory (with its reward.pt).")],
    timesteps: Annotated[str, typer.Option(help="Comma-separated RL step counts, e.g. 10000,30000,100000.")],
    results: Results = Path("results"),
    relearn: Annotated[bool, typer.Option("--relearn", help="Where reward.pt is not on this machine, learn it "
                                          "again first (kept only if it matches the record's AUCs).")] = False,
) -> None:
    """RL (and evaluation) on the reward a finished run learned, for other numbers of steps, without relearning
    it: does a low score come from the reward or from RL's length? Each length is its own run, out of Table 1."""
    from bench.run.saved_rewards import run_on_saved_reward

    try:
        steps = [int(float(t)) for t in comma_list(timesteps, "--timesteps")]
    except ValueError:
        raise BenchError(f"--timesteps must be numbers, got '{timesteps}'") from None
    if not steps or min(steps) < 1:
        raise BenchError(f"--timesteps must be positive step counts, got '{timesteps}'")
    if not (run / "record.json").exists():
        raise BenchError(f"{run} is not a finished run (no record.json)")
    for n in steps:
        rec = run_on_saved_reward(run.resolve(), n, _writable(results).resolve(), relearn=relearn)
        console.print(f"{rec.method} {rec.env} seed {rec.seed}, RL {n:,} steps on {rec.reward_from}: {rec.score:.2f}")


@app.command("backfill")
@guarded
def backfill(
    results: Results = Path("results"),
    relearn: Annotated[bool, typer.Option(help="First learn again the rewards not stored here (checked against "
                                                "each record's AUCs; trains no expert).")] = False,
    methods: Annotated[str, typer.Option(help="With --relearn: 'all' or the methods whose rewards to learn "
                                              "again.")] = "all",
    envs: Annotated[str, typer.Option(help="With --relearn: 'all' or the gymnasium ids whose runs to learn "
                                           "again.")] = "all",
    budgets: Annotated[str, typer.Option(help="With --relearn: 'all' or the budgets whose runs to learn again "
                                              "(a paper-budget reward takes hours).")] = "all",
) -> None:
    """Add diagnostics introduced after a run finished (the policy ladder, EPIC) to its record, from its stored
    reward; runs whose reward is not stored here are counted, not changed, unless --relearn learns them again
    (only runs at today's settings: a record at other settings is in no reward-quality table)."""
    from bench.core.envs import resolve_envs
    from bench.report.settings import settings_changes
    from bench.run.saved_rewards import backfill_ladder, relearn_missing
    from methods import resolve_methods

    if not (results / "runs").is_dir():
        raise BenchError(f"{results} holds no runs/ directory")
    if relearn:
        chosen = None if methods.strip() == "all" else set(resolve_methods(methods))
        env_ids = set(resolve_envs(envs))
        budget_ids = set(_budgets(budgets))
        again = relearn_missing(results, wanted=lambda r: (chosen is None or r.method in chosen) and r.env in env_ids
                                and r.budget in budget_ids and settings_changes(r) is None)
        console.print(f"rewards learned again: {len(again.relearned)}; not: {len(again.failed)}")
        for path, why in again.failed:
            console.print(f"  {path.relative_to(results)}: {why}")
    done = backfill_ladder(results)
    console.print(f"ladder diagnostics added to {len(done.added)} runs; {len(done.no_reward)} lack a stored reward "
                  f"(learn them again with `bench backfill --relearn`); {len(done.other_expert)} used another expert")


def _can_write_in(directory: Path) -> bool:
    """Whether `directory` can be written in, or created under its nearest existing ancestor."""
    existing = next(p for p in (directory.resolve(), *directory.resolve().parents) if p.exists())
    return existing.is_dir() and os.access(existing, os.W_OK)


def _budgets(arg: str) -> tuple[str, ...]:
    """A `--budgets` list: budget names, comma-separated (or `all`), each checked."""
    from bench.core.config import budget_names

    known = budget_names()
    chosen = tuple(known) if arg.strip() == "all" else tuple(comma_list(arg, "--budgets"))
    unknown = [b for b in chosen if b not in known]
    if not chosen or unknown:
        raise BenchError(f"--budgets: unknown budget(s) {', '.join(unknown) or '(none given)'} "
                         f"(choose from {', '.join(known)})")
    return chosen


@app.command("demos")
@guarded
def demos_cmd(
    env: Annotated[str, typer.Argument(help="Gymnasium id.")],
    budget: BudgetOpt = "quick",
    protocol: ProtocolOpt = None,
    results: Results = Path("results"),
    check: Annotated[Path | None, typer.Option(help="Validate this .npz file instead of collecting.")] = None,
) -> None:
    """Collect (or validate) demonstrations: expert trajectories, the random-policy baseline and the held-out
    expert episodes that the reward diagnostics (and `bench status --diagnose`) score on."""
    from bench.core import demos as demos_mod
    from bench.core.envs import get_spec
    from bench.run.inputs import baseline, held_out_expert, prepare

    b = _budget(budget, None, None, protocol)
    spec = get_spec(env).under(b.protocol)
    if check is not None:
        summary = demos_mod.summary(demos_mod.load(check, spec))
        console.print(f"{check}: valid for {env} ({b.protocol} protocol): {summary}")
        return
    inputs = prepare(env, b, _writable(results))
    console.print(f"expert demos ({inputs.demos_source}): {demos_mod.summary(inputs.demos)}")
    console.print(f"random baseline: {demos_mod.summary(baseline(inputs, results))}")
    console.print(f"held-out expert episodes: {demos_mod.summary(held_out_expert(inputs, results))}")


@experts_app.command("train")
@guarded
def experts_train(
    env: Annotated[str, typer.Argument(help="Gymnasium id.")],
    budget: BudgetOpt = "quick",
    seed: Annotated[int | None, typer.Option(help="Expert seed (default: the budget's).")] = None,
    results: Results = Path("results"),
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Train an expert; a killed run resumes from its last checkpoint when rerun."""
    from bench.core.envs import get_spec
    from bench.stages.experts import expert_key, train_expert

    spec = get_spec(env)
    b = _budget(budget, config, set_).for_env(env)
    key = expert_key(spec, b, seed)
    card = train_expert(key, _writable(results), b.eval_episodes or spec.eval_episodes, progress=not quiet())
    _print_cards([card])


@experts_app.command("eval")
@guarded
def experts_eval(
    env: Annotated[str, typer.Argument(help="Gymnasium id.")],
    budget: BudgetOpt = "quick",
    seed: Annotated[int | None, typer.Option(help="Expert seed (default: the budget's).")] = None,
    episodes: Annotated[int, typer.Option(help="Evaluation episodes.")] = 100,
    results: Results = Path("results"),
) -> None:
    """Re-score a trained expert on the true reward and update its score card."""
    from bench.core.envs import get_spec
    from bench.stages.experts import expert_key, load_expert, score_card

    spec = get_spec(env)
    key = expert_key(spec, _budget(budget, None, None).for_env(env), seed)
    load_expert(key, results)  # a clear error before anything is written
    _print_cards([score_card(key, results, episodes)])


@experts_app.command("select")
@guarded
def experts_select(
    env: Annotated[str, typer.Argument(help="Gymnasium id.")],
    seeds: Annotated[str, typer.Option(help="Comma-separated expert seeds: the candidates.")] = "0",
    episodes: Annotated[int, typer.Option(help="Selection episodes per candidate.")] = 1000,
    budget: BudgetOpt = "quick",
    results: Results = Path("results"),
) -> None:
    """Score candidate experts on the selection episodes (seeds no run uses) and name the best; the budget's
    `expert_seed` then picks it."""
    from bench.core.envs import get_spec
    from bench.stages.experts import expert_key, load_expert, selection_card

    spec = get_spec(env)
    b = _budget(budget, None, None).for_env(env)
    keys = [expert_key(spec, b, s) for s in _seeds(seeds)]
    for key in keys:
        load_expert(key, results)  # every candidate exists, before any is scored
    table = Table("expert", "selection mean ± std", "episodes", "ended early", "shortest fall")
    cards = []
    for key in keys:
        card = selection_card(key, _writable(results), episodes)
        sel, falls = card["selection"], card["selection"]["falls"]
        table.add_row(key.name, f"{sel['mean']:.2f} ± {sel['std']:.2f}", str(sel["n_episodes"]), str(len(falls)),
                      str(min(f["length"] for f in falls)) if falls else "–")
        cards.append((sel["mean"], key.name))
    console.print(table)
    console.print(f"best on the selection episodes: {max(cards)[1]}")


@experts_app.command("show")
@guarded
def experts_show(results: Results = Path("results")) -> None:
    """Score cards of every trained expert."""
    from bench.stages.experts import all_score_cards

    cards = all_score_cards(results)
    if not cards:
        console.print(f"no experts under {results / 'experts'}")
        return
    _print_cards(cards)


@app.command()
@guarded
def report(
    results: Results = Path("results"),
    out: Annotated[Path | None, typer.Option(
        help="Where to write the report; default: ./REPORT.md for ./results, else REPORT.md inside --results "
             "(a report of another directory never overwrites the project's).")] = None,
    budgets: Annotated[str, typer.Option(help="Comma-separated budgets to report (smoke runs are CI's).")]
    = "quick,paper",
) -> None:
    """Write REPORT.md from the finished runs under results/ (never trains anything)."""
    from bench.report.build import write_report

    if not results.exists():
        raise BenchError(f"--results {results} does not exist: no runs to report")
    if not results.is_dir():
        raise BenchError(f"--results {results} is not a directory")
    if out is None:
        out = Path("REPORT.md") if results.resolve() == Path("results").resolve() else results / "REPORT.md"
    if out.is_dir():
        raise BenchError(f"--out {out} is a directory: name the report's file")
    if not _can_write_in(out.parent):
        raise BenchError(f"--out {out}: cannot write in {out.parent}")
    figures = results / "figures"
    if not _can_write_in(figures):  # a results tree shared read-only: the figures go beside the report
        figures = out.parent / "figures"
        if not _can_write_in(figures):
            raise BenchError(f"cannot write the figures in {results / 'figures'} or beside --out in {figures}")
        print(f"bench: note: {results / 'figures'} cannot be written; the figures go to {figures}", file=sys.stderr)

    for problem in write_report(results, out, figures_dir=figures, budgets=_budgets(budgets)):
        err.print(f"warning: {problem}")
    console.print(f"wrote {out}")


@app.command()
@guarded
def table(
    results: Results = Path("results"),
    budget: Annotated[str | None, typer.Option(help="Only this budget's runs (default: every budget).")] = None,
    protocol: Annotated[str | None, typer.Option(help="Only this protocol's runs: paper or fixed.")] = None,
    json_lines: Annotated[bool, typer.Option("--json", help="JSON lines instead of CSV.")] = False,
) -> None:
    """The runs the report counts (today's settings, one record per run) as tidy rows on stdout: CSV, or JSON lines."""
    from bench.core.config import budget_names
    from bench.core.protocols import PROTOCOLS
    from bench.report.frame import runs_frame
    from bench.report.records import collect

    if budget is not None and budget not in budget_names():
        raise BenchError(f"--budget: unknown budget '{budget}' (choose from {', '.join(budget_names())})")
    if protocol is not None and protocol not in PROTOCOLS:
        raise BenchError(f"--protocol: unknown protocol '{protocol}' (choose from {', '.join(PROTOCOLS)})")
    if not results.is_dir():
        raise BenchError(f"--results {results} is not a directory of runs")
    frame = runs_frame(collect(results).records, results)
    if budget is not None:
        frame = frame[frame.budget == budget]
    if protocol is not None:
        frame = frame[frame.protocol == protocol]
    if json_lines:
        import json

        for row in frame.astype(object).where(frame.notna(), None).to_dict(orient="records"):
            sys.stdout.write(json.dumps(row, ensure_ascii=False) + "\n")
    else:
        frame.to_csv(sys.stdout, index=False)


@app.command()
@guarded
def perf(
    method: Annotated[str, typer.Option(help="solo-irl or logreg-irl.")] = "solo-irl",
    hidden: Annotated[int, typer.Option(help="Network width (Table 4: 1024).")] = 1024,
    batch: Annotated[int, typer.Option(help="Batch size (Table 4: 1024).")] = 1024,
    steps: Annotated[int, typer.Option(help="Timed training steps per stage.")] = 10,
    peak_size: Annotated[int, typer.Option(help="n of the n×n matmuls that measure the peak (bf16 is emulated, "
                                                "and slow, on a CPU without bf16 instructions).")] = 2048,
) -> None:
    """SOLO-IRL's (or LogReg-IRL's) training FLOP/s against this machine's matmul peak, fp32 and bf16, in one run."""
    from bench import perf as perf_mod

    if method not in perf_mod.METHODS:
        raise BenchError(f"perf measures {' or '.join(perf_mod.METHODS)}, not '{method}'")
    if peak_size < 1:
        raise BenchError(f"--peak-size must be a positive matrix size, got {peak_size}")
    res = perf_mod.run(method=method, hidden=hidden, batch=batch, steps=steps, peak_size=peak_size)
    console.print(f"device {res['device']}, {res['threads']} threads; |S| = {res['obs_dim']}, width {hidden}, "
                  f"batch {batch}")
    table = Table("", "matmul peak", f"{method} step", "achieved", "÷ own peak", "÷ bf16 peak")
    for name in perf_mod.VARIANTS:
        s = res[f"step_{name}"]
        peak = res[f"peak_{s['peak']}"]
        table.add_row(
            name, f"{peak / 1e9:.0f} GFLOP/s ({s['peak']})", f"{s['seconds_per_step'] * 1e3:.1f} ms",
            f"{s['flops'] / 1e9:.0f} GFLOP/s", f"{s['flops'] / peak:.2f}", f"{s['flops'] / res['peak_bf16']:.2f}",
        )
    console.print(table)
    agree = res["agreement"]
    gaps = ", ".join(f"{name} {gap:.4f}" for name, gap in agree.items())
    console.print(f"loss curves, mean |Δ| from fp32 seed 0: {gaps} (the noise; width "
                  f"{min(hidden, 256)}, batch {min(batch, 256)})")


@app.command()
@guarded
def status(
    results: Results = Path("results"),
    diagnose: Annotated[bool, typer.Option(
        "--diagnose", help="Score reward-learning checkpoints: AUC of f and r̃, held-out expert vs random states.",
    )] = False,
) -> None:
    """Unfinished work under results/ (experts, reward learning, RL), read from its checkpoints."""
    from bench.run.status import unfinished

    rows = unfinished(results)
    if not rows:
        console.print(f"no unfinished work under {results}")
        return
    columns = ["work", "where", "stage", "done", "of", "wall so far", "last checkpoint"]
    table = Table(*columns, *(["AUC f", "AUC r̃"] if diagnose else []))
    for u in rows:
        if u.problem:
            cells = [u.kind, u.where, u.stage, "–", "–", "–", u.problem]
        else:
            of = f"{u.total:,} ({u.done / u.total:.0%})" if u.total else "?"
            wall = f"{u.wall_s / 3600:.2f} h" if u.wall_s is not None else "?"
            cells = [u.kind, u.where, u.stage, f"{u.done:,}", of, wall, f"{u.age_s / 60:.0f} min ago"]
        if diagnose:
            cells += _interim_aucs(results, u)
        table.add_row(*cells)
    console.print(table)


def _interim_aucs(results: Path, u) -> list[str]:
    from bench.run.status import diagnose

    if u.kind != "reward learning" or u.problem:
        return ["–", "–"]
    aucs = diagnose(results, u)
    if isinstance(aucs, str):
        return [aucs, "–"]
    return [f"{aucs[k]:.3f}" if k in aucs else "–" for k in ("f", "r")]


def _print_cards(cards: list[dict]) -> None:
    table = Table("env", "algo", "steps", "seed", "return", "episodes", "train wall", "sb3", "gymnasium")
    for c in cards:
        ev, wall = c["eval"], c.get("train_wall_s")
        table.add_row(
            c["env"], c["algo"], f"{c['timesteps']:,}", str(c["seed"]), f"{ev['mean']:.2f} ± {ev['std']:.2f}",
            str(ev["n_episodes"]), f"{wall:.0f} s" if wall is not None else "–",
            str(c["versions"].get("stable-baselines3")), str(c["versions"].get("gymnasium")),
        )
    console.print(table)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
