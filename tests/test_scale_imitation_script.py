"""docs/experiments/scripts/scale_imitation.py: one run directory summarised as its files say."""

import csv
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "experiments" / "scripts"))
import scale_imitation  # noqa: E402


def _csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def test_a_run_is_read_from_its_logs_and_evaluations(tmp_path):
    run = tmp_path / "lever_seed0"
    (run / ".hydra").mkdir(parents=True)
    (run / "config.yaml").write_text("seed: 0\n")
    (run / ".hydra" / "config.yaml").write_text("seed: 0\n")  # Hydra's copy: not a run
    (run / ".hydra" / "overrides.yaml").write_text("- algo=commnet_mappo_imitation\n- threads=1\n- seed=0\n")
    _csv(run / "imitation_log.csv", [{"round": 0, "agreement": 0.8}, {"round": 1, "agreement": 0.9}])
    (run / "imitation").mkdir()
    (run / "imitation" / "metrics.json").write_text(json.dumps({"services_per_episode": 181.2}))
    services = [170.0] * 10 + [150.0] * 5
    _csv(run / "train_log.csv", [{"services": s, "collect_s": 2.0, "update_s": 4.0} for s in services])
    (run / "metrics.json").write_text(json.dumps({"services_per_episode": 201.35}))

    out = tmp_path / "summary"
    sys.argv = ["scale_imitation.py", str(tmp_path), "--out", str(out)]
    scale_imitation.main()
    (row,) = json.loads(out.with_suffix(".json").read_text())
    assert row["overrides"] == ["algo=commnet_mappo_imitation", "seed=0"]
    assert row["imitation_rounds"] == 2 and row["agreement"] == 0.9 and row["imitated_services"] == 181.2
    assert row["training_services_by_window"] == [170.0, 150.0] and row["rl_iterations"] == 15
    assert row["evaluated_services"] == 201.35 and row["rl_minutes"] == 1.5
    text = out.with_suffix(".md").read_text()
    assert "181.20 (90%)" in text and "201.35 (100%)" in text and "170 → 150" in text
