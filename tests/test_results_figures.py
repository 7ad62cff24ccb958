"""docs/results.md quotes its headline figures as the committed files it names record them.

Each table below is parsed from docs/results.md and compared, cell by cell and rounded as it is quoted there, with
its source:

- the claims and Tables ①–③: verbatim from the paper's report, docs/paper/results.md;
- the learned policies against the rules: its Tables ⑥ (the rules' IQMs) and ⑩ (greedy_local's share and CI);
- Table ⑩ of docs/learned_vs_rule/results.md, the seeds above the rule counted from its Table ⑥;
- the operations table: docs/operations/results.md, Tables ⑥ (services), ⑦ (passengers) and ⑨ (reserve, capacity);
- the scale tables: the results files of docs/experiments/results/ they name (scale_learning.py's JSON), and
  docs/scale_prior/results.md's Tables ⑥ and ⑩;
- the training times of make paper: bench/results/sweep_times.json.

The page also stays within its 250 lines: what holds now, the dated studies on their own pages.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGE = DOCS / "results.md"
MAX_LINES = 250

Table = tuple[list[str], list[list[str]]]


def read(path: Path) -> str:
    return path.read_text()


def cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def tables(text: str) -> list[tuple[int, Table]]:
    """Every Markdown table of ``text``: (offset of its first line, (header, rows))."""
    found, offset, block, start = [], 0, [], 0
    for line in text.split("\n") + [""]:
        if line.startswith("|"):
            if not block:
                start = offset
            block.append(line)
        elif block:
            found.append((start, (cells(block[0]), [cells(b) for b in block[2:]])))
            block = []
        offset += len(line) + 1
    return found


def table_after(text: str, marker: str) -> Table:
    """The first table after the first occurrence of ``marker``."""
    at = text.index(marker)
    return next(table for start, table in tables(text) if start > at)


def table_headed(text: str, *first: str) -> Table:
    """The one table whose header starts with the cells ``first``."""
    (table,) = [table for _, table in tables(text) if table[0][: len(first)] == list(first)]
    return table


def by_label(table: Table, *key_columns: int) -> dict:
    _, rows = table
    return {tuple(row[i] for i in key_columns) if len(key_columns) > 1 else row[key_columns[0]]: row for row in rows}


def unbold(cell: str) -> str:
    return cell.replace("**", "")


def first_number(cell: str) -> float:
    return float(re.match(r"-?[\d.]+", cell).group(0))


def plain(cell: str) -> str:
    """A report's cell as docs/results.md quotes a deterministic value: no ± 0 and no [x, x] CI."""
    cell = re.sub(r" ± 0(\.0+)?$", "", cell)
    ci = re.fullmatch(r"([\d.]+) \[([\d.]+), ([\d.]+)\]", cell)
    if ci and ci.group(1) == ci.group(2) == ci.group(3):
        return ci.group(1)
    return cell


def flat(text: str) -> str:
    """The prose with its line breaks and indents as single spaces."""
    return " ".join(text.split())


def percent(share: float) -> str:
    return f"{round(100 * share)} %"


@pytest.fixture(scope="module")
def page() -> str:
    return read(PAGE)


@pytest.fixture(scope="module")
def paper() -> str:
    return read(DOCS / "paper" / "results.md")


def test_the_page_stays_within_its_lines(page):
    lines = page.rstrip("\n").count("\n") + 1
    assert lines <= MAX_LINES, f"docs/results.md has {lines} lines: move dated material to docs/experiments/"


def test_the_claims_are_the_reports(page, paper):
    assert table_headed(page, "Claim") == table_after(paper, "### The paper's claims")


@pytest.mark.parametrize(
    "marker, source",
    [
        ("Table ①: reward", "### Table ①"),
        ("Table ③: transportation", "### Table ③"),
    ],
)
def test_tables_one_to_three_are_the_reports(page, paper, marker, source):
    assert table_after(page, marker) == table_after(paper, source)


PAPER_LABELS = {
    "dnn_mappo": "DNN, PPO",
    "commnet_mappo": "CommNet + CTDE, PPO",
    "iac": "IAC",
    "commnet_ctde": "CommNet + CTDE (proposed)",
}


def test_the_shares_of_the_rules_are_tables_six_and_ten(page, paper):
    iqm = by_label(table_after(paper, "### Table ⑥"), 0, 1)
    greedy = first_number(iqm["Greedy dispatcher", "POMDP"][2])
    greedy_local = first_number(iqm["Greedy dispatcher, an actor's information", "POMDP"][2])
    ten = by_label(table_after(paper, "### Table ⑩"), 0)
    header, rows = table_headed(page, "learned policy (POMDP, as evaluated)")
    assert header[1:] == ["services, IQM [95 % CI]", "seeds", "share of greedy", "share of greedy_local"]
    assert [row[0].split()[0] for row in rows] == list(PAPER_LABELS)
    for name, services, seeds, share_greedy, share_local in rows:
        source = ten[PAPER_LABELS[name.split()[0]]]
        assert unbold(services) == source[1], name
        assert seeds == source[6], name
        assert share_greedy == percent(first_number(source[1]) / greedy), name
        value, *ci = map(float, re.findall(r"[\d.]+", source[2]))
        quoted = unbold(share_local)
        expected = f"{percent(value)} [{percent(ci[0])}, {percent(ci[1])}]" if "[" in quoted else percent(value)
        assert quoted == expected, name
    assert f"serves {greedy:.2f} per episode" in flat(page)
    assert f"**{greedy_local:.2f}**" in flat(page)


LEARNED_VS_RULE_LABELS = {
    "commnet_mappo_imitation": "CommNet + CTDE, PPO (imitation)",
    "commnet_mappo_imitation_queues": "CommNet + CTDE, PPO (imitation, queues)",
    "commnet_ctde_kickstart": "CommNet + CTDE (proposed) (imitation + kickstart)",
    "commnet_ctde_imitation": "CommNet + CTDE (proposed) (imitation)",
}


def seeds_of(table_six_row: list[str]) -> list[float]:
    return [float(v) for v in re.findall(r"\d+: ([\d.]+)", table_six_row[4])]


def test_started_from_the_rule_is_table_ten_of_learned_vs_rule(page):
    report = read(DOCS / "learned_vs_rule" / "results.md")
    ten = by_label(table_after(report, "### Table ⑩"), 0)
    six = by_label(table_after(report, "### Table ⑥"), 0)
    rule = first_number(six["Greedy dispatcher, an actor's information"][2])
    header, rows = table_headed(page, "preset (POMDP, as evaluated)")
    assert header[1:] == [
        "services, IQM [95 % CI]",
        "share of greedy_local",
        "P(seed > greedy_local)",
        "seeds above the rule",
    ]
    assert [row[0].split()[0] for row in rows] == list(LEARNED_VS_RULE_LABELS)
    for name, services, share, p_above, above in rows:
        label = LEARNED_VS_RULE_LABELS[name.split()[0]]
        assert unbold(services) == ten[label][1], name
        assert unbold(share) == ten[label][2], name
        assert unbold(p_above) == ten[label][3], name
        seeds = seeds_of(six[label])
        assert above == f"{sum(s > rule for s in seeds)} of {len(seeds)}", name


OPERATIONS_LABELS = {
    "greedy_local": "Greedy dispatcher, an actor's information",
    "greedy": "Greedy dispatcher",
    "commnet_mappo": "CommNet + CTDE, PPO",
    "dnn_mappo": "DNN, PPO",
    "Monte": "Monte Carlo",
}


def test_the_operations_table_is_the_operations_report(page):
    report = read(DOCS / "operations" / "results.md")
    six = by_label(table_after(report, "### Table ⑥"), 0)
    seven = by_label(table_after(report, "### Table ⑦"), 0)
    nine = by_label(table_after(report, "### Table ⑨"), 0)
    ten = by_label(table_after(report, "### Table ⑩"), 0)
    header, rows = table_headed(page, "policy")
    assert header[1:] == [
        "services",
        "passengers lost",
        "wait, mean / 95th pct (min)",
        "boarded within patience",
        "diversions",
        "emergency landings",
        "FATO waits",
        "charger wait (aircraft-min)",
    ]
    assert [row[0].split()[0] for row in rows] == list(OPERATIONS_LABELS)
    for row in rows:
        label = OPERATIONS_LABELS[row[0].split()[0]]
        _, _, arrived, _, lost, boarded, wait, p95, _ = seven[label]
        _, _, diversions, _, _, fato, charger, emergency, _ = nine[label]
        expected = [
            plain(six[label][2]),
            plain(lost),
            f"{wait.split()[0]} / {p95.split()[0]}",
            f"{first_number(boarded):.2f}",
            plain(diversions),
            plain(emergency),
            plain(fato),
            plain(charger),
        ]
        assert row[1:] == expected, label
    assert f"Of {arrived.split()[0]} passengers arriving per episode" in flat(page)
    value, lo, hi = map(float, re.findall(r"[\d.]+", ten["CommNet + CTDE, PPO"][2]))
    assert f"serves {percent(value)} [{percent(lo)}, {percent(hi)}] of greedy_local" in flat(page)


def scale_result(file: str) -> dict:
    return json.loads((DOCS / "experiments" / "results" / file).with_suffix(".json").read_text())


CHECKPOINTS = {"best 25-iteration window": "best_window", "best on validation episodes": "validated"}


def test_the_scale_rows_are_their_results_files(page):
    header, rows = table_headed(page, "preset", "learner")
    assert header[3:] == [
        "× Monte Carlo, seeds 0–4",
        "seeds ≥ 5×",
        "training min",
        "the target, as the file records it",
        "file",
    ]
    assert [row[0] for row in rows] == ["`+experiment=scale`", "`+experiment=scale_ctde`"]
    monte_carlo = set()
    for _, learner, checkpoint, multiples, at_five, minutes, target, file in rows:
        result = scale_result(file.strip("`"))
        algo, key = learner.split()[0], CHECKPOINTS[checkpoint]
        runs = sorted((r for r in result["runs"] if r["algo"] == algo), key=lambda r: r["seed"])
        assert [r["seed"] for r in runs] == [0, 1, 2, 3, 4], file
        times = [r[key]["x_monte_carlo"] for r in runs]
        assert multiples == ", ".join(f"{x:.2f}" for x in times), file
        assert at_five == f"{sum(x >= 5 for x in times)} of {len(runs)}", file
        assert minutes == f"{min(r['minutes'] for r in runs):.1f}–{max(r['minutes'] for r in runs):.1f}", file
        summary = result["learners"][algo]
        met = summary[f"target_met_{key}"]
        assert target == f"{summary[f'seeds_meeting_target_{key}']} of {len(runs)} seeds, {'met' if met else 'not met'}"
        monte_carlo.add(f"{result['monte_carlo_mean']:.2f}")
    assert len(monte_carlo) == 1
    assert f"Carlo ({monte_carlo.pop()} services per episode)" in flat(page)
    greedy = scale_result("scale_learning_entropy003.md")["greedy_mean"]
    assert f"Greedy serves {greedy:.2f} here" in flat(page)


def test_the_rule_prior_row_is_the_scale_prior_report(page):
    report = read(DOCS / "scale_prior" / "results.md")
    six = by_label(table_after(report, "### Table ⑥"), 0)
    ten = by_label(table_after(report, "### Table ⑩"), 0)
    label = "CommNet + CTDE, PPO (rule prior)"
    rule = first_number(six["Greedy dispatcher, an actor's information"][2])
    seeds = seeds_of(six[label])
    minutes = [r["minutes"] for r in scale_result("scale_prior_10seeds.md")["runs"] if r["algo"] == "commnet_mappo"]
    _, (row,) = table_headed(page, "preset", "services, IQM [95 % CI]", "share of greedy_local")
    assert row[0] == "`+experiment=scale_prior`"
    expected = [
        ten[label][1],
        f"{100 * first_number(six[label][2]) / rule:.1f} %",
        f"{min(seeds):.2f} to {max(seeds):.2f}",
        ten[label][3].removesuffix(" (1 seed)"),
        f"{sum(s > rule for s in seeds)} of {len(seeds)}",
        f"{min(minutes):.1f}–{max(minutes):.1f}",
    ]
    assert [unbold(c) for c in row[1:]] == expected
    assert f"greedy_local serves {rule:.2f} there" in flat(page)


def test_the_training_times_are_sweep_times(page):
    times = json.loads((ROOT / "bench" / "results" / "sweep_times.json").read_text())
    seconds = {(s["label"], s["obs"].upper()): s["seconds"] for s in times["settings"]}
    minutes = {algo: sum(runs) / len(runs) / 60 for (algo, obs), runs in seconds.items() if obs == "POMDP"}

    def span(*algos: str) -> str:
        low, high = min(minutes[a] for a in algos), max(minutes[a] for a in algos)
        return f"{low:.1f}–{high:.1f}"

    quoted = (
        f"iac {minutes['iac']:.1f} min per POMDP run, the TD actor-critics {span('commnet_ctde', 'hybrid', 'dnn')}, "
        f"the PPO learners {span('commnet_mappo', 'commnet_ippo', 'hybrid_mappo', 'dnn_mappo')}"
    )
    assert quoted in flat(page)
    header, rows = table_headed(page, "sweep")
    assert header[-1] == "training, job-minutes"
    for sweep, algos, obs, _, job_minutes in rows:
        total = sum(sum(seconds.get((algo, obs), [])) for algo in algos.split(", "))
        assert job_minutes == f"{total / 60:.0f}", sweep
    assert f"{times['total_seconds'] / 60:.0f} job-minutes in all" in flat(page)


def bound_rows(report: Path) -> dict:
    """A bound.md's table by algorithm label: (services per episode, share of bound as IQM [CI]), a
    single seed's value without its "(1 seed)"."""
    one = " (1 seed)"
    return {
        row[0]: (row[2].removesuffix(one), row[3].removesuffix(one))
        for row in table_headed(read(report), "Algorithm")[1]
    }


def test_the_bound_table_is_its_files(page):
    """Each setting's row: arrivals, bound and the flown plan from its oracle.json; services and shares
    from the bound.md beside its report (rules: one value, quoted plain)."""
    _, rows = table_headed(page, "setting (evaluation)")
    settings = {
        "the paper's": ("paper/oracle.json", "paper/bound.md", "learned_vs_rule/bound.md",
                        "CommNet + CTDE, PPO (imitation)"),
        "`env=operations`": ("operations/oracle.json", "operations/bound.md", "operations_imitation/bound.md",
                             "CommNet + CTDE, PPO (imitation)"),
        "scale:": ("../bench/results/oracle_scale/oracle.json", "scale_prior/bound.md", "scale_prior/bound.md",
                   "CommNet + CTDE, PPO (rule prior)"),
    }  # fmt: skip
    assert [next(k for k in settings if row[0].startswith(k)) for row in rows] == list(settings)
    for row, (oracle, rules, learned, label) in zip(rows, settings.values()):
        summary = json.loads((DOCS / oracle).read_text())["summary"]
        assert row[1:3] == [f"{summary['arrivals_mean']:.2f}", f"{summary['upper_bound_mean']:.2f}"], row[0]
        services, share = bound_rows(DOCS / rules)["Greedy dispatcher, an actor's information"]
        assert unbold(row[3]) == f"{plain(services)}, {plain(share)}", row[0]
        services, share = bound_rows(DOCS / learned)[label]
        assert unbold(row[4]).endswith(f" {first_number(services):.2f}, {share}"), row[0]
        if "plan_services_mean" in summary:
            assert row[5] == f"{summary['plan_services_mean']:.2f}, {summary['plan_share_of_bound']:.3f}"
        else:
            assert row[5] == "not run"
