"""Which records a report reads and how it groups them: every finished record (corrupted ones named), one record per
run, the sections of budget × protocol, the methods' own declarations (`ReportInfo`) and the fixed orders of
methods and envs. Shared by every section; imports no section."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from bench.core.envs import BENCHMARK_ENVS
from bench.core.protocols import protocol_of
from bench.core.store import RECORD
from bench.report.settings import OtherSettings, method_changes, settings_changes
from bench.run.record import RunRecord

REFERENCE_ROWS = {"expert": "Expert", "random": "Random"}
"""The two rows of every table that are not methods, with their paper Table 1 names."""


ORACLE_MARK = " (queries the expert)"
"""Beside the name of a method that queries the expert while learning (`ReportInfo.queries_expert`)."""


def role(name: str) -> str:
    """What a row is: "reference" (the expert and random rows), "control", "queries-expert" (not ranked beside the
    others) or "method"."""
    if name in REFERENCE_ROWS:
        return "reference"
    if (info := method_info(name)) is not None and info.control is not None:
        return "control"
    return "queries-expert" if queries_expert(name) else "method"


def role_mark(name: str) -> str:
    """Beside a row's name in a table that ranks methods: what keeps it out of the ranking, if anything."""
    return {"control": " (control)", "queries-expert": ORACLE_MARK}.get(role(name), "")


def queries_expert(name: str) -> bool:
    """The method asks the expert for actions on its own states (DAgger): not comparable with the others."""
    return (i := method_info(name)) is not None and i.queries_expert


def method_info(name: str):
    """The report's facts about a method, as the method declares them (`methods.base.ReportInfo`); None for the
    reference rows and for a method no longer installed."""
    from methods import available
    from methods.base import report_info

    cls = available().get(name)
    return report_info(cls) if cls is not None else None


def methods_where(predicate) -> list[str]:
    """The installed methods whose ReportInfo satisfies `predicate`, in report order."""
    from methods import available

    return ordered(m for m in available() if predicate(method_info(m)))


def paper_row(name: str) -> str | None:
    if name in REFERENCE_ROWS:
        return REFERENCE_ROWS[name]
    info = method_info(name)
    return info.paper_row if info else None


def control_method(kind: str) -> str | None:
    """The method that is the survival or the ceiling control, if one is installed."""
    found = methods_where(lambda i: i.control == kind)
    return found[0] if found else None


@dataclass
class Collected:
    records: list[RunRecord] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    superseded: list[str] = field(default_factory=list)
    """Records left out because a later one of the same run counts (`one_record_per_run`)."""
    other_settings: list[tuple[RunRecord, OtherSettings]] = field(default_factory=list)
    """Records made at other settings (expert, RL, the method's config) than their budget gives today, with how
    they differ (`settings_changes`): kept and listed, never in a table beside today's runs."""
    reward_only: list[RunRecord] = field(default_factory=list)
    """Reward-only runs (`bench run --stages reward`): reward learning and its diagnostics, no RL, no score."""
    on_saved_reward: list[RunRecord] = field(default_factory=list)
    """RL on another run's saved reward (`bench rl-length`): the score against RL's length, never in Table 1."""
    fewer_demos: list[RunRecord] = field(default_factory=list)
    """Runs given only the first N demonstration episodes (`bench run --demos-n`): the score against N, never in
    Table 1."""


def section_of(budget: str, protocol: str) -> str:
    """A report section: one budget under one protocol (`quick`, `quick-fixed`); `paper`-protocol sections keep the
    budget's name, which the figures of records made before the protocol was an axis are named after."""
    return protocol_of(protocol).section(budget)


def section_key(record: RunRecord) -> str:
    return section_of(record.budget, record.protocol)


def collect(results: Path) -> Collected:
    """Every finished record; a corrupted one is listed by path, not fatal. Records made before the protocol was
    an axis ran under `paper`."""
    out = Collected()
    for path in sorted((results / "runs").glob(f"*/*/*/*/{RECORD}")):
        try:
            rec = RunRecord.load(path.parent)
        except (OSError, ValueError) as e:  # pydantic's ValidationError is a ValueError
            out.problems.append(f"{path.relative_to(results)}: unreadable record ({type(e).__name__}: {e})")
            continue
        if rec.reward_only:  # no RL, no score: an ablation of the reward, never in Table 1
            out.reward_only.append(rec)
        elif rec.on_saved_reward:  # another run's reward, RL of another length: not a Table 1 run
            out.on_saved_reward.append(rec)
        elif rec.config.get("demos_n") is not None:  # fewer demonstrations than the grid's: the demo-count axis
            out.fewer_demos.append(rec)
        else:
            out.records.append(rec)
    changes = {id(r): settings_changes(r) for r in out.records}  # None: today's settings
    out.other_settings = [(r, changes[id(r)]) for r in out.records if changes[id(r)]]
    out.records, superseded = one_record_per_run([r for r in out.records if not changes[id(r)]])
    out.superseded = [f"{old.dir.relative_to(results)}: superseded by {new.dir.relative_to(results)} (same "
                     "method, env, budget, protocol and seed; the later finished record counts)"
                     for old, new in superseded]
    return out


def run_identity(record: RunRecord) -> tuple:
    """What Table 1 counts once: one method on one env with one seed, under one budget and protocol (a sweep
    point is its own run)."""
    return (record.method, record.env, record.budget, record.protocol, record.seed, *record.sweep_point)


def one_record_per_run(records: list[RunRecord]) -> tuple[list[RunRecord], list[tuple[RunRecord, RunRecord]]]:
    """The one rule for two finished records of one run (e.g. after a key field changed, the run was redone
    under its new key): the later finished one counts (`finished_at`; records made before it was logged count
    as older, then by directory name), everywhere the report reads records. Returns the records that count and
    (superseded, kept) pairs, which the report names."""
    latest: dict[tuple, RunRecord] = {}
    superseded = []
    for rec in sorted(records, key=lambda r: (r.finished_at or "", str(r.dir))):
        key = run_identity(rec)
        if key in latest:
            superseded.append((latest[key], rec))
        latest[key] = rec
    kept = {id(r) for r in latest.values()}
    return [r for r in records if id(r) in kept], superseded


def ordered(names) -> list[str]:
    """Reference rows first, then methods by their declared order, then by name."""
    def key(name: str) -> tuple[int, str]:
        if name in REFERENCE_ROWS:
            return list(REFERENCE_ROWS).index(name) - 10, name
        info = method_info(name)
        return (info.order if info else 1000), name

    return sorted(set(names), key=key)


def envs_in(recs: list[RunRecord]) -> list[str]:
    return env_order({r.env for r in recs})


def env_order(present: set[str]) -> list[str]:
    """The benchmark's envs in their fixed order, then any other env by name."""
    return [e for e in BENCHMARK_ENVS if e in present] + sorted(present - set(BENCHMARK_ENVS))


def main_runs(recs: list[RunRecord]) -> list[RunRecord]:
    """Runs of the grid proper (sweep runs are reported in Fig. 8 only)."""
    return [r for r in recs if r.sweep is None]


def run_curves(record: RunRecord) -> dict:
    """The run's logged curves (curves.json: name → [(step, value)]), or none where it kept none."""
    path = record.dir / "curves.json"
    return json.loads(path.read_text()) if path.exists() else {}


def first_run(recs: list[RunRecord], method: str, env: str) -> RunRecord | None:
    found = sorted((r for r in recs if r.method == method and r.env == env), key=lambda r: r.seed)
    return found[0] if found else None


REPORTED_BUDGETS = ("quick", "paper")
"""What `bench report` covers unless asked (`--budgets`): smoke numbers mean nothing (CI runs them)."""


@dataclass(frozen=True)
class Part:
    """One table section of the report: a budget under a protocol (Table 1, normalised scores, cost, reward
    quality, figures)."""

    budget: str
    protocol: str

    @property
    def key(self) -> str:
        return section_of(self.budget, self.protocol)

    @property
    def title(self) -> str:
        return f"budget `{self.budget}`, protocol `{self.protocol}`"

    @property
    def heading(self) -> str:
        """The heading of the part's own section of the report."""
        return f"Budget `{self.budget}`, protocol `{self.protocol}`"

    def subheading(self, name: str) -> str:
        """A heading within the part's section, unique in the report (a link can name it)."""
        return f"{name} (`{self.budget}`, `{self.protocol}`)"


@dataclass(frozen=True)
class Report:
    """What every section renders from: the records of the budgets reported, where they and the figures are."""

    got: Collected
    budgets: tuple[str, ...]
    results: Path
    figures: Path

    @property
    def parts(self) -> list[Part]:
        """The table sections with records, `fixed` first within a budget."""
        present = {(r.budget, r.protocol) for r in self.got.records}
        return [Part(b, p) for b in self.budgets for p in ("fixed", "paper") if (b, p) in present]

    def runs(self, part: Part) -> list[RunRecord]:
        """The grid runs of one table section (no sweep points)."""
        return main_runs([r for r in self.got.records if section_key(r) == part.key])

    def has_methods(self, part: Part) -> bool:
        return any(r.method not in REFERENCE_ROWS for r in self.runs(part))


def load_report(results: Path, figures: Path, budgets: tuple[str, ...] = REPORTED_BUDGETS) -> Report:
    """Every record under `results`, those of `budgets` kept (other budgets' runs are named nowhere)."""
    got = collect(results)
    got.records = [r for r in got.records if r.budget in budgets]
    got.reward_only = [r for r in got.reward_only if r.budget in budgets]
    got.on_saved_reward = [r for r in got.on_saved_reward if r.budget in budgets]
    got.fewer_demos = [r for r in got.fewer_demos if r.budget in budgets]
    got.other_settings = [(r, o) for r, o in got.other_settings if r.budget in budgets]
    return Report(got, budgets, results, figures)


def proposed_method() -> str | None:
    from methods import available

    return next((m for m in sorted(available()) if method_info(m).proposed), None)


def variant(record: RunRecord) -> str:
    """What a run changed against its budget's config of the method for its env ("faithful" where nothing): an
    ablation's own options, without the budget's sizes that every run at that budget shares."""
    return ", ".join(f"{k}={ran}" for k, (ran, _) in method_changes(record).items()) or "faithful"
