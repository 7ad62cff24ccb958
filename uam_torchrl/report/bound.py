"""Each run's services as a share of the perfect-information bound: per evaluation episode, the most
passengers any policy could deliver (``upper_bound`` in oracle.json, written by
``python -m uam_torchrl.oracle``), and the remaining headroom.

    python -m uam_torchrl.report.bound <marl_eval.json> <oracle.json> [--task dallas_pomdp] [--out <dir>]
        [--eval-seed 2023] [--against <label>] [--pdf]

writes ``<out>/bound.md`` and ``<out>/figures/bound_*.png`` (default ``<out>``: the folder of
marl_eval.json) from those two files alone; ``python -m uam_torchrl.report <dirs> --bound
oracle.json`` adds the same to the full report from the run directories. report/precipice.py says
what each figure shows and how the scores are aggregated.

A run's share in episode k is its services in k / the bound of k; its share is the mean over the
episodes, and the table gives the IQM [bootstrap 95 % CI] (stats.iqm_interval) and the mean ± 95 %
CI (stats.Estimate) of the runs' shares per algorithm. An episode whose bound is 0 (no passenger could
be delivered) has no share: it is left out of every share, and the report says which. oracle.json
is refused unless its evaluation (eval.seed, eval.episodes) is the runs' (the bound is per episode),
and, where both name a map, unless its map is theirs.

oracle.json::

    {"env": {...}, "eval": {"seed": 2023, "episodes": 100, "num_envs": 100},
     "episodes": [{"episode": 0, "arrivals": 117, "upper_bound": 103.2, "plan_services": 95, ...}, ...],
     "summary": {...}}
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uam_torchrl.report import paper, precipice
from uam_torchrl.report.claims import LIKE_FOR_LIKE_RULES
from uam_torchrl.report.figures import Figure
from uam_torchrl.report.marl_eval import ENVIRONMENT
from uam_torchrl.report.runs import ReportError, Setting
from uam_torchrl.report.stats import Estimate, Interval, iqm_interval
from uam_torchrl.report.tables import Table, ordered_labels

BOUND_MD = "bound.md"
FIGURE_PREFIX = "bound_"
EXCESS_TOLERANCE = 1e-6  # passengers: services above the bound by more than this are reported


class BoundError(ReportError):
    """An oracle.json the bound report cannot use, or one that is not for these runs; the message names it."""


def _default_eval_seed() -> int:
    from uam_torchrl.config import EvalConfig

    return int(EvalConfig().seed)


@dataclass(frozen=True)
class Oracle:
    """oracle.json, checked: one entry per evaluation episode, in order."""

    path: Path
    seed: int
    episodes: int
    upper_bound: np.ndarray  # (episodes,)
    plan_services: np.ndarray | None  # (episodes,); None when the file has none
    arrivals: np.ndarray | None
    env: dict

    @property
    def kept(self) -> np.ndarray:
        """The episodes that have a share (a bound above 0)."""
        return self.upper_bound > 0

    @property
    def skipped(self) -> list[int]:
        return [int(k) for k in np.flatnonzero(~self.kept)]


def _number(path: Path, k: int, entry: dict, key: str, *, required: bool) -> float | None:
    value = entry.get(key)
    if value is None:
        if required:
            raise BoundError(f"{path}: episode {k} has no {key}")
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise BoundError(f"{path}: episode {k} has {key} = {value!r}; expected a finite number >= 0")
    return float(value)


def read_oracle(path: str | Path) -> Oracle:
    """oracle.json, or a BoundError naming the file and what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise BoundError(f"{path} does not exist; write it with python -m uam_torchrl.oracle")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise BoundError(f"{path} is not valid JSON ({error})") from None
    if (
        not isinstance(data, dict)
        or not isinstance(data.get("eval"), dict)
        or not isinstance(data.get("episodes"), list)
    ):
        raise BoundError(f"{path} is not an oracle.json: expected an object with 'eval' and a list of 'episodes'")
    evaluation = data["eval"]
    seed, count = evaluation.get("seed"), evaluation.get("episodes")
    for key, value in (("seed", seed), ("episodes", count)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise BoundError(f"{path}: eval.{key} = {value!r}; expected an integer")
    entries = data["episodes"]
    if len(entries) != count:
        raise BoundError(f"{path} lists {len(entries)} episodes but its eval.episodes is {count}")
    bounds, plans, arrivals = [], [], []
    for k, entry in enumerate(entries):
        if not isinstance(entry, dict) or entry.get("episode") != k:
            found = entry.get("episode") if isinstance(entry, dict) else entry
            raise BoundError(
                f"{path}: entry {k} is episode {found!r}; expected the evaluation episodes listed in order, 0 first"
            )
        bounds.append(_number(path, k, entry, "upper_bound", required=True))
        plans.append(_number(path, k, entry, "plan_services", required=False))
        arrivals.append(_number(path, k, entry, "arrivals", required=False))
    if any(p is None for p in plans) and not all(p is None for p in plans):
        missing = [k for k, p in enumerate(plans) if p is None]
        raise BoundError(f"{path}: episodes {missing[:10]} have no plan_services but others do")
    return Oracle(
        path,
        int(seed),
        int(count),
        np.asarray(bounds, dtype=float),
        None if plans and plans[0] is None else np.asarray(plans, dtype=float),
        None if any(a is None for a in arrivals) else np.asarray(arrivals, dtype=float),
        data.get("env") if isinstance(data.get("env"), dict) else {},
    )


def check_evaluation(oracle: Oracle, *, seed: int | None, episodes: int, what: str) -> None:
    """Refuse ``oracle`` unless it is for the evaluation ``what`` played (eval.seed, eval.episodes)."""
    if (seed is not None and seed != oracle.seed) or episodes != oracle.episodes:
        theirs = f"eval.seed={seed}" if seed is not None else "an unknown eval.seed"
        raise BoundError(
            f"{oracle.path} is for eval.seed={oracle.seed} with {oracle.episodes} episodes, but {what} played "
            f"{theirs} with {episodes} episodes: the bound is per evaluation episode, so it must be computed for "
            f"the runs' evaluation (python -m uam_torchrl.oracle with eval.seed={seed} eval.episodes={episodes})"
        )


def _map_stem(value) -> str | None:
    return Path(str(value)).stem if value else None


@dataclass
class Entry:
    """One algorithm (setting) of the runs: its seeds and each seed's services per evaluation episode."""

    label: str
    obs: str
    seeds: list[int]
    services: np.ndarray  # (runs, episodes)


@dataclass
class Row:
    entry: Entry
    shares: np.ndarray  # (runs, kept episodes): services / bound
    run_shares: np.ndarray  # (runs,): each run's mean share
    iqm: Interval
    mean: Estimate
    services: Estimate  # services per episode, mean over seeds
    headroom: Estimate  # passengers per episode below the bound
    excess: tuple[int, float]  # (run, episode) pairs above the bound, and the most by which


@dataclass
class BoundReport:
    oracle: Oracle
    rows: list[Row]
    source: str
    task: str | None = None  # the marl_eval.json task read, None for the full report's settings
    notes: list[str] = field(default_factory=list)
    against: str | None = None  # the reference label of the probability of improvement

    @property
    def observabilities(self) -> list[str]:
        return list(dict.fromkeys(row.entry.obs for row in self.rows))

    def name(self, row: Row) -> str:
        name = paper.display_name(row.entry.label)
        return f"{name} ({row.entry.obs.upper()})" if len(self.observabilities) > 1 else name

    def row(self, label: str, obs: str) -> Row | None:
        return next((r for r in self.rows if r.entry.label == label and r.entry.obs == obs), None)

    def interval(self, label: str, obs: str) -> Interval | None:
        """IQM [95 % CI] over seeds of each run's mean share of the bound; None for a setting not read."""
        row = self.row(label, obs)
        return row.iqm if row is not None else None

    def format_share(self, label: str, obs: str) -> str:
        interval = self.interval(label, obs)
        return interval.format(3) if interval is not None else "–"

    def pairs(self) -> list[tuple[str, str]]:
        """(each setting, the reference) by figure name, per observability: the reference is
        ``against`` where given, else the best rule that reads no more than an actor observes
        (highest IQM share), else the greedy dispatcher, else the first setting in table order."""
        pairs = []
        for obs in self.observabilities:
            rows = [r for r in self.rows if r.entry.obs == obs]
            reference = self._reference(rows)
            pairs += [(self.name(r), self.name(reference)) for r in rows if r is not reference]
        return pairs

    def _reference(self, rows: list[Row]) -> Row:
        by_label = {r.entry.label: r for r in rows}
        if self.against is not None and self.against in by_label:
            return by_label[self.against]
        rules = [r for r in rows if r.entry.label in LIKE_FOR_LIKE_RULES]
        if rules:
            return max(rules, key=lambda r: r.iqm.estimate)
        return by_label.get("greedy", rows[0])

    def table(self) -> Table:
        several = len(self.observabilities) > 1
        rows = []
        for row in self.rows:
            cells = [paper.display_name(row.entry.label), *([row.entry.obs.upper()] if several else [])]
            cells += [
                str(len(row.entry.seeds)),
                row.services.format(2),
                row.iqm.format(3),
                row.mean.format(3),
                row.headroom.format(2),
            ]
            rows.append(cells)
        oracle, kept = self.oracle, self.oracle.kept
        blank = ["–"] if several else []
        if oracle.plan_services is not None:
            plan_share = float(np.mean(oracle.plan_services[kept] / oracle.upper_bound[kept]))
            rows.append(
                ["Clairvoyant plan (oracle.json)", *blank, "–", f"{oracle.plan_services.mean():.2f}", "–"]
                + [f"{plan_share:.3f} (one plan)", f"{(oracle.upper_bound - oracle.plan_services).mean():.2f}"]
            )
        rows.append(["Upper bound (oracle.json)", *blank, "–", f"{oracle.upper_bound.mean():.2f}", "1", "1", "0"])
        where = f" ({self.task})" if self.task else ""
        return Table(
            "bound",
            f"Share of the perfect-information bound{where}",
            [
                "Algorithm",
                *(["obs"] if several else []),
                "seeds",
                "services / episode",
                "share of bound, IQM [95 % CI]",
                "share of bound, mean ± 95 % CI",
                "headroom, passengers / episode",
            ],
            rows,
            "A run's share: its passengers delivered in each evaluation episode over that episode's upper bound "
            "(the most any policy could deliver, knowing every arrival: oracle.json), averaged over the "
            f"episodes{' that have a bound above 0' if oracle.skipped else ''}; then over seeds, the IQM "
            "[percentile-bootstrap 95 % CI] and the mean ± 95 % t-interval. Headroom: the bound minus the "
            "services, per episode, mean ± 95 % CI over seeds. The clairvoyant plan is what a plan knowing "
            "every arrival delivers (oracle.json's plan_services). The figures' CIs are rliable's, from other "
            "bootstrap resamples than the table's: they agree within the bootstrap's own error.",
        )

    def draw(self, out_dir: Path, *, pdf: bool = True) -> list[Figure]:
        """The rliable figures (report/precipice.py) into ``out_dir``; old bound_* figures there go first."""
        out_dir = Path(out_dir)
        for stale in out_dir.glob(f"{FIGURE_PREFIX}*.p[nd][gf]"):
            stale.unlink()
        scores = {self.name(row): row.shares for row in self.rows}
        figures, _, _ = precipice.draw(scores, self.pairs(), out_dir, pdf=pdf)
        return figures

    def markdown(self, figures: list[Figure], base: Path, heading: str = "##") -> str:
        """Notes, table and figures (paths relative to ``base``) as markdown, under ``heading`` level."""
        lines = [f"- {note}" for note in self.notes] + ([""] if self.notes else [])
        lines += [self.table().markdown().replace("### ", f"{heading}# ", 1)]
        for figure in figures:
            png = figure.png.relative_to(base).as_posix()
            pdf = f" ([PDF]({figure.pdf.relative_to(base).as_posix()}))" if figure.pdf is not None else ""
            lines += [f"{heading}# {figure.title}", "", f"![{figure.title}]({png})", "", f"{figure.caption}{pdf}", ""]
        return "\n".join(lines)


def _row(entry: Entry, oracle: Oracle) -> Row:
    kept = oracle.kept
    shares = entry.services[:, kept] / oracle.upper_bound[kept]
    run_shares = shares.mean(1)
    above = entry.services - oracle.upper_bound > EXCESS_TOLERANCE
    most = float((entry.services - oracle.upper_bound)[above].max()) if above.any() else 0.0
    return Row(
        entry,
        shares,
        run_shares,
        iqm_interval(run_shares),
        Estimate.of(run_shares),
        Estimate.of(entry.services.mean(1)),
        Estimate.of((oracle.upper_bound - entry.services).mean(1)),
        (int(above.sum()), most),
    )


def bound_report(
    entries: list[Entry], oracle: Oracle, source: str, *, task: str | None = None, against: str | None = None
) -> BoundReport:
    """The shares of ``entries`` (each already checked against ``oracle``), in the tables' order."""
    if not oracle.kept.any():
        raise BoundError(f"{oracle.path}: every episode's upper bound is 0, so no run has a share of it")
    labels = ordered_labels({(e.label, e.obs): None for e in entries})
    order = {(label, obs): k for k, (label, obs) in enumerate((lab, o) for lab in labels for o in ("pomdp", "fomdp"))}
    entries = sorted(entries, key=lambda e: (order.get((e.label, e.obs), len(order)), e.label, e.obs))
    rows = [_row(entry, oracle) for entry in entries]
    arrivals = f" (arrivals: {oracle.arrivals.mean():.1f})" if oracle.arrivals is not None else ""
    notes = [
        f"Upper bound: {oracle.path.name} for eval.seed={oracle.seed}, {oracle.episodes} evaluation episodes: "
        f"{oracle.upper_bound.mean():.2f} passengers per episode on average{arrivals}."
    ]
    if oracle.skipped:
        notes.append(
            f"{len(oracle.skipped)} of the {oracle.episodes} episodes have an upper bound of 0 (no passenger could "
            f"be delivered) and so no share; they are left out of every share (services and headroom count them): "
            f"episode {', '.join(map(str, oracle.skipped))}."
        )
    for row in rows:
        count, most = row.excess
        if count:
            notes.append(
                f"{row.entry.label} ({row.entry.obs.upper()}) delivers more than the bound in {count} (seed, "
                f"episode) pairs, by up to {most:.2f} passengers: the bound does not hold there; check that "
                f"{oracle.path.name} is for these runs' environment."
            )
    report = BoundReport(oracle, rows, source, task=task, notes=notes, against=against)
    if against is not None and not any(r.entry.label == against for r in rows):
        raise BoundError(f"--against {against!r} is not among the algorithms: {', '.join(e.label for e in entries)}")
    return report


# ---------------------------------------------------------------- inputs


def entries_from_marl_eval(
    data: dict, oracle: Oracle, *, task: str | None = None, eval_seed: int | None = None, source: str = "the runs"
) -> tuple[list[Entry], str]:
    """Every algorithm of one task of a marl_eval.json (report/marl_eval.py's layout), checked
    against ``oracle``; (entries, the task read). ``task`` None: the file's only task, or dallas_pomdp."""
    tasks = data.get(ENVIRONMENT) if isinstance(data, dict) else None
    if not isinstance(tasks, dict) or not tasks:
        raise BoundError(f"{source} holds no {ENVIRONMENT!r} evaluations (not a marl_eval.json of this project)")
    if task is None:
        task = next(iter(tasks)) if len(tasks) == 1 else "dallas_pomdp" if "dallas_pomdp" in tasks else None
        if task is None:
            raise BoundError(f"{source} holds the tasks {', '.join(sorted(tasks))}: choose one with --task")
    if task not in tasks:
        raise BoundError(f"{source} has no task {task!r}; it holds {', '.join(sorted(tasks))}")
    obs = task.rsplit("_", 1)[-1]
    entries = []
    for algorithm, runs in tasks[task].items():
        seeds, services = [], []
        for run, entry in sorted(runs.items(), key=lambda item: _seed_number(item[0])):
            values = np.asarray(((entry or {}).get("absolute_metrics") or {}).get("services", []), dtype=float)
            check_evaluation(
                oracle, seed=eval_seed, episodes=len(values), what=f"{source} ({task}, {algorithm}, {run})"
            )
            if not np.isfinite(values).all():
                raise BoundError(f"{source}: {task}, {algorithm}, {run} has services that are not numbers")
            seeds.append(_seed_number(run))
            services.append(values)
        if seeds:
            entries.append(Entry(algorithm, obs, seeds, np.stack(services)))
    if not entries:
        raise BoundError(f"{source}: task {task} has no runs")
    return entries, task


def _seed_number(run: str) -> int:
    try:
        return int(str(run).rsplit("_", 1)[-1])
    except ValueError:
        return -1


def entries_from_settings(settings: dict[tuple[str, str], Setting], oracle: Oracle) -> list[Entry]:
    """Every setting of the full report, each run checked against ``oracle`` (its config's eval.seed
    and eval.episodes, its map where oracle.json names one); services per episode from eval_episodes.csv."""
    oracle_map = _map_stem((oracle.env or {}).get("map_file"))
    entries = []
    for (label, obs), setting in settings.items():
        seeds, services = [], []
        for run in setting.runs:
            evaluation = run.config.get("eval") if isinstance(run.config.get("eval"), dict) else {}
            if "seed" not in evaluation or "episodes" not in evaluation:
                raise BoundError(
                    f"{run.path}: its saved config has no eval.seed and eval.episodes, so its evaluation episodes "
                    f"cannot be matched to {oracle.path}"
                )
            values = run.episodes["services"].sum(-1)
            if not np.isfinite(values).all():
                raise BoundError(f"{run.path}: eval_episodes.csv has services that are not numbers")
            check_evaluation(oracle, seed=int(evaluation["seed"]), episodes=int(evaluation["episodes"]), what=run.name)
            check_evaluation(
                oracle, seed=int(evaluation["seed"]), episodes=len(values), what=f"{run.name} (eval_episodes.csv)"
            )
            run_map = _map_stem((run.config.get("env") or {}).get("map_file", "dallas"))
            if oracle_map is not None and run_map != oracle_map:
                raise BoundError(f"{oracle.path} is for the map {oracle_map!r} but {run.name} ran on {run_map!r}")
            seeds.append(run.seed)
            services.append(values)
        entries.append(Entry(label, obs, seeds, np.stack(services)))
    return entries


def from_settings(settings: dict[tuple[str, str], Setting], oracle_path: str | Path) -> BoundReport:
    """The full report's bound (``python -m uam_torchrl.report <dirs> --bound oracle.json``)."""
    oracle = read_oracle(oracle_path)
    return bound_report(entries_from_settings(settings, oracle), oracle, "the runs")


# ---------------------------------------------------------------- the command


def write_bound(report: BoundReport, out_dir: Path, command: str, *, pdf: bool = False) -> tuple[Path, list[Figure]]:
    """``out_dir``/bound.md and its figures in ``out_dir``/figures."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = report.draw(out_dir / "figures", pdf=pdf)
    runs = sum(len(row.entry.seeds) for row in report.rows)
    lines = [
        "# Share of the perfect-information bound",
        "",
        f"Generated by `{command}` from {runs} runs of {len(report.rows)} algorithms"
        f"{f' ({report.task})' if report.task else ''}; nothing here is typed by hand.",
        "",
        report.markdown(figures, out_dir, heading="#"),
    ]
    path = out_dir / BOUND_MD
    path.write_text("\n".join(lines).rstrip() + "\n")
    return path, figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m uam_torchrl.report.bound",
        description="Each algorithm's share of the perfect-information bound (oracle.json), from a "
        "marl_eval.json: bound.md and rliable's figures.",
    )
    parser.add_argument("marl_eval", type=Path, help="a report's marl_eval.json (e.g. docs/paper/marl_eval.json)")
    parser.add_argument("oracle", type=Path, help="oracle.json from python -m uam_torchrl.oracle")
    parser.add_argument("--task", default=None, help="the task to read (default: the only one, or dallas_pomdp)")
    parser.add_argument(
        "--out", type=Path, default=None, help="where bound.md and figures/ go (default: beside marl_eval.json)"
    )
    parser.add_argument(
        "--eval-seed",
        type=int,
        default=None,
        help="the runs' eval.seed, which marl_eval.json does not record (default: the config's, 2023)",
    )
    parser.add_argument(
        "--against", default=None, help="the algorithm every other is compared with (default: the reference rule)"
    )
    parser.add_argument("--pdf", action="store_true", help="also write each figure as PDF")
    args = parser.parse_args(argv)
    command = f"python -m uam_torchrl.report.bound {args.marl_eval} {args.oracle}"
    for flag, value in (
        ("--task", args.task),
        ("--out", args.out),
        ("--eval-seed", args.eval_seed),
        ("--against", args.against),
    ):
        command += f" {flag} {value}" if value is not None else ""
    command += " --pdf" if args.pdf else ""
    try:
        oracle = read_oracle(args.oracle)
        try:
            data = json.loads(args.marl_eval.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise BoundError(f"{args.marl_eval} cannot be read as JSON ({error})") from None
        seed = args.eval_seed if args.eval_seed is not None else _default_eval_seed()
        entries, task = entries_from_marl_eval(data, oracle, task=args.task, eval_seed=seed, source=str(args.marl_eval))
        report = bound_report(entries, oracle, str(args.marl_eval), task=task, against=args.against)
        if args.eval_seed is None:
            report.notes.insert(
                1,
                "marl_eval.json does not record the evaluation seed: the runs are taken to have played "
                f"eval.seed={seed}.",
            )
        path, figures = write_bound(report, args.out or args.marl_eval.parent, command, pdf=args.pdf)
    except ReportError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"{len(report.rows)} algorithms ({task}) -> {path}, {len(figures)} figures in {path.parent / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
