"""What the seeds benches share: their report's header and files, and the refusal of a bad count."""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

RESULTS = Path(__file__).parent / "results"


def cpu_model() -> str:
    """The CPU's model name, family and model (the gains depend on them, and a VM's model name can
    be as bare as "AMD EPYC": docs/performance.md), from /proc/cpuinfo."""
    try:
        fields = {}
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
        if "model name" in fields:
            return f"{fields['model name']} (family {fields.get('cpu family', '?')}, model {fields.get('model', '?')})"
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def report_header(benchmark: str, threads: int) -> dict:
    """What every bench report here starts with: its name, when, torch, the CPU and its threads."""
    return {
        "benchmark": benchmark,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "torch": torch.__version__,
        "cpu": cpu_model(),
        "threads": threads,
    }


def write_report(out: str | Path, report: dict, text: str) -> None:
    """A bench's report as ``out``.json and its table as ``out``.md, the table printed too."""
    print(text)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    out.with_suffix(".md").write_text(text)
    print(f"-> {out.with_suffix('.json')}, {out.with_suffix('.md')}")


def at_least(flag: str, value: int, low: int, why: str = "") -> None:
    """Refuse ``flag``'s ``value`` below ``low`` in one line naming both (``why``: the reason, if any)."""
    if value < low:
        reason = f"{why}; " if why else ""
        raise SystemExit(f"{flag} {value} is not allowed: {reason}expected >= {low}")
