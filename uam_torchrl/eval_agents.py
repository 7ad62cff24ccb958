"""The evaluation's per-agent arrays, kept in ``eval_agents.csv`` beside ``metrics.json``.

metrics.json holds summaries (scalars, and small dicts of them); what has one value per aircraft
goes to eval_agents.csv, one row per agent (at 1 000 aircraft metrics.json stayed 2.7 MB
otherwise). The CSV's columns:

- ``agent``: the agent's index, 0 … J − 1;
- ``per_agent.<name>``: the agent's mean of ``<name>`` over the evaluation episodes (services,
  landings, vertiport_types, landings_incl_start, vertiport_types_incl_start, reward, min_soc,
  energy_used_kwh, separation_losses, collisions, lost);
- ``per_agent_std_over_episodes.<name>``: its standard deviation over the episodes (services,
  landings_incl_start, vertiport_types_incl_start, landings, vertiport_types);
- ``energy_kwh_over_time.<t>``: its battery energy (kWh) at step t = 0 (after reset) … T, mean over
  the episodes (paper Fig. 13).

:func:`read_evaluation` gives metrics.json with these keys back in the layout metrics.json had
before (``per_agent[name][agent]``, ``energy_kwh_over_time[agent][step]``), for a new evaluation and
for one written before the split alike. Imports neither torch nor TorchRL.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from uam_torchrl.rundir import AGENTS_CSV, METRICS, write_rows_atomic

# The evaluation summary's keys whose values are per agent: {name: [agent]} or [agent][step].
PER_AGENT_KEYS = ("per_agent", "per_agent_std_over_episodes", "energy_kwh_over_time")


def split_per_agent(summary: dict) -> tuple[dict, dict]:
    """(``summary`` without its per-agent arrays: metrics.json, the arrays: eval_agents.csv)."""
    metrics = {key: value for key, value in summary.items() if key not in PER_AGENT_KEYS}
    per_agent = {key: summary[key] for key in PER_AGENT_KEYS if key in summary}
    return metrics, per_agent


def _columns(per_agent: dict) -> dict[str, list]:
    """Each CSV column (but ``agent``) as its values over the agents."""
    columns = {}
    for key, value in per_agent.items():
        if isinstance(value, dict):  # {name: [agent]}
            columns.update({f"{key}.{name}": values for name, values in value.items()})
        else:  # [agent][step]
            steps = len(value[0]) if value else 0
            columns.update({f"{key}.{t}": [row[t] for row in value] for t in range(steps)})
    return columns


def write_agents_csv(path: str | Path, per_agent: dict) -> None:
    """One row per agent of the arrays ``split_per_agent`` set apart (the module docstring's columns);
    floats written exactly (Python's shortest repr), so reading them back gives the same numbers."""
    columns = _columns(per_agent)
    agents = len(next(iter(columns.values()), []))
    rows = ([j, *(values[j] for values in columns.values())] for j in range(agents))
    write_rows_atomic(Path(path), ["agent", *columns], rows)


def read_agents_csv(path: str | Path) -> dict:
    """eval_agents.csv back in metrics.json's layout: ``{"per_agent": {name: [agent]}, …,
    "energy_kwh_over_time": [agent][step]}``."""
    with Path(path).open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if not header or header[0] != "agent":
            found = "empty" if header is None else f"its first column is {header[0]!r}"
            raise ValueError(f"{path}: not an eval_agents.csv ({found}; expected a header row starting with 'agent')")
        try:
            rows = sorted((list(map(float, row)) for row in reader), key=lambda row: row[0])
        except (ValueError, IndexError) as error:
            raise ValueError(f"{path}: row {reader.line_num} is not a row of numbers ({error})") from None
    grouped: dict[str, dict[str, list[float]]] = {}
    for k, column in enumerate(header[1:], start=1):
        key, _, name = column.partition(".")
        grouped.setdefault(key, {})[name] = [row[k] for row in rows]
    out = {}
    for key, named in grouped.items():
        if all(name.isdigit() for name in named):  # [agent][step]
            steps = sorted(named, key=int)
            out[key] = [[named[t][j] for t in steps] for j in range(len(rows))]
        else:
            out[key] = named
    return out


def read_evaluation(directory: str | Path) -> dict:
    """An evaluation's metrics.json with its per-agent arrays from eval_agents.csv, when it has one
    (an evaluation written before they moved there holds them in metrics.json itself)."""
    directory = Path(directory)
    metrics = json.loads((directory / METRICS).read_text())
    if (directory / AGENTS_CSV).is_file():
        metrics.update(read_agents_csv(directory / AGENTS_CSV))
    return metrics
