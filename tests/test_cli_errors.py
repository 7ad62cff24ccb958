"""Every bad input to run.py is refused before anything is created: one line on stderr that names the
value, key or file and what is allowed, exit code 2, and the file tree exactly as it was."""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from conftest import DALLAS_SITES, ROOT, run_py

from uam_torchrl import cli

SMOKE = ["train=smoke", "logger=csv", "eval.episodes=2", "eval.num_envs=2", "eval.video=false"]


def _map(**changes) -> dict:
    sites = [dict(site, arrivals_per_h=10.0) for site in DALLAS_SITES.values()]
    raw = {"name": "bad", "area_half_width_m": 40_000.0, "vertiports": sites}
    for key, value in changes.items():
        if key.startswith("site_"):  # site_B_latitude=95: one field of one site
            _, site_id, field = key.split("_", 2)
            site = next(s for s in sites if s["id"] == site_id)
            site.pop(field) if value is None else site.__setitem__(field, value)
        elif value is None:
            raw.pop(key)
        else:
            raw[key] = value
    return raw


MAPS = {
    "lat95": _map(site_B_latitude=95.0),
    "lon_text": _map(site_C_longitude="west"),
    "no_latitude": _map(site_D_latitude=None),
    "no_sites": _map(vertiports=None),
    "one_site": _map(vertiports=[dict(DALLAS_SITES["A"], arrivals_per_h=1.0)]),
    "bad_width": _map(area_half_width_m=-5.0),
    "small_area": _map(area_half_width_m=1_000.0),
    "same_ids": _map(site_E_id="A"),
    "bad_rate": _map(site_A_arrivals_per_h=-3.0),
}

# (argv, what the one line must say). {name} is a path in the workspace below.
CASES = [
    # The command line and Hydra's composition.
    (
        ["algo=ppo_magic"],
        r"Could not find 'algo/ppo_magic' Available options in 'algo': commnet_ctde, .*monte_carlo, oracle_plan$",
    ),
    (["obs=partial"], r"Could not find 'obs/partial' .*fomdp, pomdp"),
    (["train=forever"], r"Could not find 'train/forever' .*paper, smoke"),
    (["env=mars"], r"Could not find 'env/mars' .*dallas"),
    (["logger=paper"], r"Could not find 'logger/paper'"),
    (["+experiment=nope"], r"Could not find 'experiment/nope' .*paper_fomdp"),
    (["foo=1"], r"Could not override 'foo'.* Key 'foo' not in 'RunConfig'"),
    (["algo.lr_actr=0.1"], r"Key 'lr_actr' not in 'AlgoConfig'"),
    (["trainer.lr_actr=0.1"], r"Key 'lr_actr' not in 'TDActorCriticConfig'"),
    (["trainer=sarsa"], r"Could not find 'trainer/sarsa' Available options in 'trainer': dqn, none, ppo, td_ac"),
    (["actor=transformer"], r"Could not find 'actor/transformer' Available options in 'actor': commnet, greedy"),
    (["seed=abc"], r"seed=abc Value 'abc' of type 'str' could not be converted to Integer"),
    (["actor.hidden=big"], r"actor.hidden=big .*could not be converted to Integer"),
    (["eval.video=maybe"], r"eval.video=maybe .*Value 'maybe' is not a valid bool"),
    (["seed=0,1"], r"Ambiguous value for argument 'seed=0,1'.*--multirun"),
    (["-cd", "{workspace}"], r"--config-dir is not allowed: run.py composes conf/config.yaml"),
    (["--config-name", "other"], r"--config-name is not allowed"),
    # Run-level values and the device.
    (["threads=0"], r"threads = 0 is not allowed; expected an integer >= 1"),
    (["label='  '"], r"label = '  ' is not allowed"),
    (["device=tpu"], r"device = 'tpu' is not allowed; expected 'cpu', 'cuda', 'cuda:<index>' or 'mps'"),
    (["device=cuda:99"] if torch.cuda.is_available() else ["device=cuda"], r"device = 'cuda(:99)?' is not allowed"),
    (
        ["logger.wandb_mode=cloud"],
        r"logger.wandb_mode = 'cloud' is not allowed; expected one of \('offline', 'online'\)",
    ),
    # The env's values.
    (["env.num_agents=0"], r"env.num_agents = 0 is not allowed; expected an integer >= 1"),
    (["env.dt_s=-30"], r"env.dt_s = -30.0 .*> 0"),
    (["env.episode_length_s=100"], r"env.episode_length_s = 100.0 .*whole number"),
    (["env.observation_range_m=0"], r"env.observation_range_m = 0.0"),
    (["env.compile=maybe"], r"env.compile=maybe .*Value 'maybe' is not a valid bool"),
    (["env.collision_distance_m=-1"], r"env.collision_distance_m = -1.0 .*>= 0"),
    (["env.landing_radius_m=nan"], r"env.landing_radius_m = nan .*finite"),
    (["env.initial_pads=anywhere"], r"env.initial_pads = 'anywhere' .*'random', 'round_robin'"),
    (["env.obs_mode=partial"], r"env.obs_mode = 'partial' is not allowed; expected one of \('pomdp', 'fomdp'\)"),
    (["env.aircraft.seats=0"], r"env.aircraft.seats = 0 .*integer >= 1"),
    (["env.aircraft.cruise_speed_m_s=-1"], r"env.aircraft.cruise_speed_m_s = -1.0"),
    (["env.battery.capacity_kwh=0"], r"env.battery.capacity_kwh = 0.0 .*> 0"),
    (["env.battery.initial_soc=1.5"], r"env.battery.initial_soc = 1.5 .*\(0, 1\]"),
    (["env.demand.queue_capacity=0"], r"env.demand.queue_capacity = 0"),
    (["env.demand.patience_s=0"], r"env.demand.patience_s = 0.0 .*> 0"),
    (["env.demand.demand_scale=-1"], r"env.demand.demand_scale = -1.0 .*>= 0"),
    (["env.demand.arrivals_per_h=[1.0,2.0]"], r"arrivals_per_h = \[1.0, 2.0\] .*5 vertiports"),
    (["env.reward.service=inf"], r"env.reward.service = inf .*finite"),
    (
        ["env.observation.nearest_aircraft=0"],
        r"env.observation.nearest_aircraft = 0 is not allowed; expected an integer >= 1",
    ),
    (["env.reward.shaping=dense"], r"env.reward.shaping = 'dense'"),
    (["env.reserve.soc=1.5"], r"error: env.reserve.soc = 1.5 is not allowed; expected a share in \[0, 1\)$"),
    (["env.map_file=''"], r"error: env.map_file = '' is not allowed; expected a map name or path$"),
    (["env.capacity.stands=-1"], r"error: env.capacity.stands = -1 is not allowed"),
    # Values that break an assumption of the simulator, with the bound and why (docs/environment.md §4).
    (
        ["env.landing_radius_m=1e9"],
        r"env.landing_radius_m = 1000000000.0 is not allowed for map .*dallas.yaml: it exceeds the area's "
        r"half-width of 32000 m, so it no longer limits where an aircraft may land; expected at most 32000 m",
    ),
    (
        ["env.dt_s=120"],
        r"env.landing_radius_m = 4000.0 is not allowed with moves of 8851 m \(cruise_speed_m_s × dt_s\): a move "
        r"longer than a landing disc is wide \(8000 m\) can pass over a pad .*expected landing_radius_m >= 4426 m",
    ),
    # The map: a name, a path, and each kind of bad field (blamed on its own site).
    (["env.map_file=atlantis"], r"env.map_file = 'atlantis' is not a packaged map \(dallas, dfw_metro\)"),
    (["env.map_file={missing_map}"], r"env.map_file = '.*missing.yaml': map file .* does not exist"),
    (["env.map_file={not_yaml}"], r"map file .*not_yaml.yaml: not valid YAML"),
    (["env.map_file={top_list}"], r"map file .*top_list.yaml: expected a mapping at top level, got list"),
    (["env.map_file={lat95}"], r"vertiports\[1\] \(B\): field 'latitude' must be in \[-90, 90\], got 95.0"),
    (["env.map_file={lon_text}"], r"vertiports\[2\]: field 'longitude' must be a finite number, got 'west'"),
    (["env.map_file={no_latitude}"], r"vertiports\[3\] is missing field 'latitude'"),
    (["env.map_file={no_sites}"], r"missing field 'vertiports'"),
    (["env.map_file={one_site}"], r"field 'vertiports' needs at least 2 vertiports, got 1"),
    (["env.map_file={bad_width}"], r"field 'area_half_width_m' must be > 0, got -5.0"),
    (["env.map_file={small_area}"], r"lies outside the area \[-1000, 1000\] m"),
    (["env.map_file={same_ids}"], r"field 'id' must be unique"),
    (["env.map_file={bad_rate}"], r"vertiports\[0\] \(A\): field 'arrivals_per_h' must be >= 0, got -3.0"),
    # The algorithm, training and evaluation.
    (["trainer.gamma=1.5"], r"trainer.gamma = 1.5 is not allowed; expected a number in \[0, 1\]"),
    (["actor.hidden=0"], r"actor.hidden = 0 is not allowed; expected an integer >= 1"),
    (["critic.depth=-1"], r"critic.depth = -1 is not allowed; expected an integer >= 0"),
    (["actor=random"], r"actor = 'random' with trainer = 'td_ac' is not allowed: it has nothing to learn"),
    (["algo=monte_carlo", "actor=commnet"], r"actor = 'commnet' with trainer = 'none' is not allowed"),
    (["algo=dqn", "critic=centralized"], r"critic = 'centralized' with trainer = 'dqn' is not allowed"),
    (["algo=monte_carlo", "+trainer.entropy_cof=1"], r"trainer.entropy_cof is not allowed: no trainer has it"),
    (["algo=commnet_ctde_literal", "trainer=ppo"], r"Key 'importance_weight_clip' not in 'PPOConfig'"),
    (["trainer.td_lambda=2"], r"trainer.td_lambda = 2.0 is not allowed"),
    (
        ["trainer.updates_per_episode=5", "trainer.replay=false"],
        r"trainer.updates_per_episode = 5 needs trainer.replay = true",
    ),
    (["train.num_envs=0"], r"train.num_envs = 0 is not allowed"),
    (["train.checkpoint_every=0"], r"train.checkpoint_every = 0 is not allowed"),
    (["train.keep_best=0"], r"train.keep_best = 0 is not allowed"),
    (
        ["train.checkpoint_every=10", "train.keep_best=25"],
        r"train.keep_best = 25 is not allowed with train.checkpoint_every = 10: every window must end on a "
        r"checkpoint; expected a multiple of 10",
    ),
    (["train.keep_best_by=best"], r"train.keep_best_by = 'best' is not allowed; expected one of \('training', 'v"),
    (["train.keep_best_by=validation"], r"train.keep_best_by = 'validation' .*with train.keep_best = null"),
    (
        ["train.keep_best=1", "train.keep_best_by=validation", "train.validation_seed=2023"],
        r"train.validation_seed = 2023 is not allowed: it is eval.seed, the held-out evaluation episodes",
    ),
    (["train.episodes=-1"], r"train.episodes = -1 is not allowed; expected an integer >= 0"),
    (["eval.episodes=0"], r"eval.episodes = 0 is not allowed"),
    (["eval.num_envs=0"], r"eval.num_envs = 0 is not allowed"),
    (["eval.exploration=greedy"], r"eval.exploration = 'greedy' is not allowed; expected one of"),
    # Run directories: a finished run is never written to, a new run never lands in a used directory.
    (
        ["hydra.run.dir={finished}", "seed=7"],
        r"hydra.run.dir = '.*finished' holds a finished run \(metrics.json\); its results are never overwritten",
    ),
    (
        ["hydra.run.dir={cut}"],
        r"hydra.run.dir = '.*cut' holds a run that did not finish \(.hydra, checkpoints, "
        r"config.yaml, .*\); it is never overwritten: use resume=.*cut to continue it",
    ),
    (["hydra.run.dir={notes}"], r"hydra.run.dir = '.*notes' already holds notes.txt; a new run needs a new or empty"),
    # Resuming, and the checkpoint files it reads.
    (["resume={workspace}/nowhere"], r"resume = '.*nowhere': no such directory"),
    (["resume={empty}"], r"resume=.*empty: no checkpoint and no config.yaml there"),
    (["resume={finished}"], r"resume = '.*finished' is a finished run \(metrics.json is written\): nothing to resume"),
    (
        ["resume={cut}", "seed=5"],
        r"seed beside resume=.*cut is not allowed: a resumed run continues with its own "
        r"config \(only threads may be given\)",
    ),
    (["resume={cut}", "hydra.run.dir={workspace}/elsewhere"], r"hydra.run.dir beside resume=.* is not allowed"),
    (
        ["resume={truncated}"],
        r"no checkpoint in .*truncated/checkpoints loads: .*latest.pt: not a readable "
        r"checkpoint \(EOFError.*iter_000002.pt: not a readable checkpoint \(UnpicklingError",
    ),
    (
        ["resume={zipbroken}"],
        r"no checkpoint in .*zipbroken/checkpoints loads: .*latest.pt: not a readable checkpoint \(RuntimeError",
    ),
    (["resume={foreign}"], r"foreign/checkpoints/latest.pt: not a checkpoint of this project \(no 'iteration' entry\)"),
    (
        ["resume={hostile}"],
        r"no checkpoint in .*hostile/checkpoints loads: .*latest.pt: refused unread: it holds posix.system, which "
        r"the safe loader does not run",
    ),
    (["resume={configless}"], r"configless/checkpoints/latest.pt: .*its 'config' entry is a NoneType, expected a dict"),
    # an old checkpoint's flat algo node (the layout before the trainer/actor/critic groups)
    (["resume={impossible}"], r"Key 'gamma' not in 'AlgoConfig'"),
    # Seeds trained together (seeds=[...]).
    (["seeds=[]"], r"seeds = \[\] is not allowed; expected a list of one or more seeds"),
    (["seeds=[0,1,0]"], r"seeds = \[0, 1, 0\] is not allowed: seed 0 is repeated"),
    (["seeds=[0,-1]"], r"seeds\[1\] = -1 is not allowed; expected an integer >= 0"),
    (["seeds=3"], r"override seeds=3 Invalid value assigned: int is not a ListConfig"),
    (["seed=2", "seeds=[0,1]"], r"seed beside seeds is not allowed: seeds=\[...\] trains each of its seeds"),
    (["resume={cut}", "seeds=[0,1]"], r"seeds beside resume=.*cut is not allowed: a resumed run continues"),
]


def _tree(root: Path) -> dict[str, tuple]:
    """Every file and directory under root: its kind, size, modification time and content hash."""
    tree = {}
    for path in sorted(root.rglob("*")):
        stat = path.stat()
        digest = hashlib.sha1(path.read_bytes()).hexdigest() if path.is_file() else None
        tree[str(path.relative_to(root))] = (path.is_dir(), stat.st_size, stat.st_mtime_ns, digest)
    return tree


@pytest.fixture(scope="module")
def workspace(finished_run, tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """A directory to run in, holding finished, cut-short and broken runs and bad map files."""
    root = tmp_path_factory.mktemp("workspace")
    shutil.copytree(finished_run, root / "finished")
    shutil.copytree(finished_run, root / "cut")
    (root / "cut" / "metrics.json").unlink()
    (root / "empty").mkdir()
    (root / "notes").mkdir()
    (root / "notes" / "notes.txt").write_text("a user's own file\n")
    for name, content in {
        "truncated": {"latest.pt": b"", "iter_000002.pt": b"garbage"},
        "zipbroken": {"latest.pt": b"PK\x03\x04broken zip"},
    }.items():
        (root / name / "checkpoints").mkdir(parents=True)
        for file, data in content.items():
            (root / name / "checkpoints" / file).write_bytes(data)
    (root / "foreign" / "checkpoints").mkdir(parents=True)
    torch.save({"weights": torch.zeros(2)}, root / "foreign" / "checkpoints" / "latest.pt")
    for name, change in {"hostile": {"notes": _Payload(root / "code_ran")}, "configless": {"config": None}}.items():
        shutil.copytree(root / "cut", root / name)
        for file in (root / name / "checkpoints").glob("*.pt"):
            torch.save({**torch.load(file, weights_only=True), **change}, file)
    (root / "impossible" / "checkpoints").mkdir(parents=True)
    torch.save(
        {"iteration": 2, "config": {"algo": {"name": "dnn", "gamma": 1.5}}, "algo": {}},
        root / "impossible" / "checkpoints" / "latest.pt",
    )
    maps = root / "maps"
    maps.mkdir()
    for name, raw in MAPS.items():
        (maps / f"{name}.yaml").write_text(yaml.safe_dump(raw))
    (maps / "not_yaml.yaml").write_text("name: [unclosed\n  : :")
    (maps / "top_list.yaml").write_text(yaml.safe_dump([1, 2]))
    paths = {
        "workspace": str(root),
        "missing_map": str(maps / "missing.yaml"),
        **{
            name: str(root / name)
            for name in (
                *("finished", "cut", "empty", "notes", "truncated", "zipbroken", "foreign", "impossible"),
                *("hostile", "configless"),
            )
        },
        **{name: str(maps / f"{name}.yaml") for name in [*MAPS, "not_yaml", "top_list"]},
    }
    return root, paths


class _Payload:
    """Unpickled, it would run a command that leaves ``marker`` (the safe loader never unpickles it)."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        import os

        return os.system, (f"touch {self.marker}",)


def _must_not_run(prepared):
    pytest.fail("the input was not refused before the run started")


def test_the_table_is_large_and_its_cases_distinct():
    assert len(CASES) >= 40
    assert len({tuple(argv) for argv, _ in CASES}) == len(CASES)


@pytest.mark.parametrize("argv,message", CASES, ids=[" ".join(argv)[:60] for argv, _ in CASES])
def test_a_bad_input_is_one_line_and_changes_nothing(workspace, argv, message, capsys, monkeypatch):
    root, paths = workspace
    monkeypatch.chdir(root)  # where a new run's outputs/ would appear
    before = _tree(root)
    base = [] if any(arg.startswith("resume=") for arg in argv) else SMOKE  # a resume takes its run's config
    code = cli.main([*base, *(arg.format(**paths) for arg in argv)], job=_must_not_run)
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == cli.REFUSED
    assert len(lines) == 1 and lines[0].startswith("run.py: error: "), lines
    assert re.search(message, lines[0]), lines[0]
    assert _tree(root) == before
    assert not (root / "code_ran").exists()  # no checkpoint's code ran


def test_a_job_killed_before_hydra_wrote_its_config_can_be_run_again_not_resumed(tmp_path, capsys):
    killed = tmp_path / "killed"
    (killed / ".hydra").mkdir(parents=True)
    (killed / ".hydra" / "hydra.yaml").write_text("hydra: {}\n")  # the config.yaml beside it never came
    (killed / "run.log").write_text("")
    assert cli.main([f"resume={killed}"], job=_must_not_run) == cli.REFUSED
    assert f"start it again with hydra.run.dir={killed}" in capsys.readouterr().err
    argv = [*SMOKE, f"hydra.run.dir={killed}"]
    assert cli.prepare(argv).run_dir == killed  # nothing of a run is there to keep
    (killed / ".hydra" / "config.yaml").write_text("seed: 0\n")  # now Hydra's record of the run is whole
    with pytest.raises(FileExistsError, match="holds a run that did not finish"):
        cli.prepare(argv)


def test_from_the_shell_a_refusal_is_one_line_and_creates_no_directory(tmp_path):
    done = run_py(tmp_path, *SMOKE, "trainer.gamma=1.5")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "run.py: error: trainer.gamma = 1.5 is not allowed; expected a number in [0, 1]"
    ]
    assert list(tmp_path.iterdir()) == []


def test_an_old_layout_command_line_is_refused_naming_its_key(tmp_path):
    done = run_py(tmp_path, *SMOKE, "algo.gamma=0.9")  # before the trainer/actor/critic groups: algo.<key>
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and re.search(r"^run.py: error: .*Key 'gamma' not in 'AlgoConfig'", lines[0]), lines
    assert list(tmp_path.iterdir()) == []


def test_hydra_full_error_shows_the_traceback(tmp_path):
    import os

    done = run_py(tmp_path, *SMOKE, "trainer.gamma=1.5", env={**os.environ, "HYDRA_FULL_ERROR": "1"})
    assert done.returncode != 0
    assert "Traceback (most recent call last)" in done.stderr and "trainer.gamma = 1.5 is not allowed" in done.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["0", "true", "yes", " 1", ""])
def test_hydra_full_error_is_read_as_hydra_reads_it(value, monkeypatch, capsys):
    """Only HYDRA_FULL_ERROR=1 shows tracebacks (hydra/_internal/utils.py reads the exact "1"): any
    other value leaves the one-line refusal."""
    monkeypatch.setenv("HYDRA_FULL_ERROR", value)
    assert cli.main([*SMOKE, "trainer.gamma=1.5"], job=_must_not_run) == cli.REFUSED
    assert capsys.readouterr().err.strip().splitlines() == [
        "run.py: error: trainer.gamma = 1.5 is not allowed; expected a number in [0, 1]"
    ]
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(ValueError, match=r"trainer.gamma = 1.5"):
        cli.main([*SMOKE, "trainer.gamma=1.5"], job=_must_not_run)


def test_a_failure_while_running_is_one_line_that_points_to_its_traceback(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where the run's directory is made

    def fails(prepared):
        error = RuntimeError("the collector lost a worker")
        error.add_note("(traceback in outputs/x/error.txt)")
        raise error

    assert cli.main(["train=smoke"], job=fails) == cli.FAILED
    assert capsys.readouterr().err.strip().splitlines() == [
        "run.py: error: RuntimeError: the collector lost a worker (traceback in outputs/x/error.txt) "
        "(HYDRA_FULL_ERROR=1 shows the traceback)"
    ]


def test_hydra_flags_go_to_hydra_unchecked(tmp_path):
    done = subprocess.run(
        [sys.executable, str(ROOT / "run.py"), "--cfg", "job", "algo=dnn"], capture_output=True, text=True, cwd=tmp_path
    )
    assert done.returncode == 0 and "name: dnn" in done.stdout
    assert list(tmp_path.iterdir()) == []
