"""bench/scale.py: end to end on a tiny grid (each point measured in its own process, the training
row, the table and the figure written), its fits on a cost of known coefficients, and bad input."""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("scale_bench", ROOT / "bench" / "scale.py")
scale = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(scale)


@pytest.mark.slow
def test_the_scale_bench_measures_each_point_in_its_own_process_and_plots(tmp_path):
    """The smallest grid that still varies both J and N (J = 2, 12; N = 5: the Dallas map, N = 12: a
    generated city) under both observations: 8 point processes, and one training row at 2 envs
    (--train-slots 8). Still proves: every point runs in its own process without error, num_envs =
    agent-slots / J, the observation size follows J and N for the paper's observation and not for
    the k-nearest one (J = 12 > 8 nearest aircraft), a real training rate, the log-log slopes of real
    measurements, the table and the figure. The fits need 5 points per observation (this grid has 4:
    the fit is left empty, as the bench does); test_the_fits_recover_a_known_cost checks them."""
    out = tmp_path / "scale.json"
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "bench" / "scale.py"),
            *("--agents", "2", "12"),
            *("--vertiports", "5", "12"),
            *("--agent-slots", "48"),
            *("--seconds", "0.05"),
            *("--train-agents", "4"),
            *("--train-slots", "8"),
            *("--out", str(out)),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(out.read_text())
    assert len(report["points"]) == 2 * 2 * 2 and all("error" not in p for p in report["points"])
    for point in report["points"]:
        assert point["agent_steps_per_s"] > 0 and point["num_envs"] == max(1, 48 // point["agents"])
        assert point["obs_size"] == (
            3 + 8 + 6 + 4 * point["vertiports"] + 4
            if point["nearest"]
            else 3 + point["agents"] - 1 + 5 * point["vertiports"] + 4
        )
    (training,) = report["training"]
    assert training["agent_frames_per_s"] > 0 and training["num_envs"] == 2 and training["agents"] == 4
    assert len(report["slopes"]) == 2 * 2 * 2 and all(math.isfinite(s) for s in report["slopes"].values())
    assert report["fits"] == {name: {} for name in report["fits"]} and len(report["fits"]) == 4
    table = (tmp_path / "scale.md").read_text()
    assert (tmp_path / "scale.png").stat().st_size > 0 and "| commnet_mappo J |" in table
    assert "| 12 | 12 | 4 | k-nearest | 69 |" in table  # 3 + 8 + 6 + 4·12 + 4


# value = c0 + B·(c1·J + c2·J² + c3·J·N + c4·N), B = num_envs: bench/scale.py's TERMS, in order.
KNOWN = {"step_ms": (0.3, 2e-3, 4e-5, 1e-4, 5e-3), "peak_mib": (20.0, 0.05, 1e-3, 2e-3, 0.01)}


def test_the_fits_recover_a_known_cost(tmp_path):
    """--summarize on points made from a cost of known coefficients: each fit gives them back with no
    error, the fleet that fills 24 GiB is the root of the memory cost, and the table and figure are
    written again (the fit and its consumers, without measuring)."""
    points = []
    for nearest in (False, True):
        for n in (5, 12):
            for j in (2, 6, 12, 30):
                b = max(1, 48 // j)
                point = {"agents": j, "vertiports": n, "num_envs": b, "nearest": nearest, "obs_size": 1}
                for value, (c0, c1, c2, c3, c4) in KNOWN.items():
                    point[value] = c0 + b * (c1 * j + c2 * j * j + c3 * j * n + c4 * n)
                point["agent_steps_per_s"] = 1e3 * b * j / point["step_ms"]
                points.append(point)
    training = {"agents": 4, "num_envs": 2, "agent_frames_per_s": 1e3, "collect_s": 1.0, "update_s": 0.5}
    earlier = tmp_path / "earlier.json"
    earlier.write_text(json.dumps({"points": points, "training": [training]}))
    out = tmp_path / "scale.json"
    assert scale.main(["--summarize", str(earlier), "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    for observation in ("paper", "nearest"):
        for value, coefficients in KNOWN.items():
            fit = report["fits"][f"{observation}_{value}"]
            assert [fit[term] for term in scale.TERMS] == pytest.approx(coefficients, rel=1e-6), (observation, value)
            assert fit["max_relative_error"] < 1e-9
        # One environment on 20 vertiports: c2·J² + (c1 + 20·c3)·J + c0 + 20·c4 = 24 GiB.
        c0, c1, c2, c3, c4 = KNOWN["peak_mib"]
        b, c = c1 + 20 * c3, c0 + 20 * c4 - 24 * 1024
        fills = report["memory_limit"][observation]["agents_at_24_gib_one_env_n20"]
        assert fills == round((-b + math.sqrt(b * b - 4 * c2 * c)) / (2 * c2))
    assert report["points"] == points and report["training"] == [training]
    assert out.with_suffix(".png").stat().st_size > 0
    assert "| nearest_peak_mib | 20 | 0.05 | 0.001 | 0.002 | 0.01 | 0 % |" in out.with_suffix(".md").read_text()


def test_a_bad_size_is_refused(capsys):
    with pytest.raises(SystemExit) as refused:
        scale.main(["--agents", "0"])
    assert refused.value.code == 2 and "--agents = [0] is not allowed" in capsys.readouterr().err
