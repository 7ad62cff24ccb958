"""Episode videos: the GIF evaluation writes beside metrics.json, the render CLI that replays an
evaluation episode of a checkpoint exactly, MP4 output, and bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.render import FrameRenderer, snapshot, write_video
from uam_torchrl.rundir import VIDEO_GIF

ROOT = Path(__file__).resolve().parents[1]
EPISODE_S = 600.0  # 20 steps of 30 s: 21 frames


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uam_torchrl.render", *args], capture_output=True, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("render") / "run"
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "run.py"),
            "algo=commnet_ctde",
            "train=smoke",
            "logger=csv",
            f"env.episode_length_s={EPISODE_S}",
            "eval.episodes=4",
            "eval.num_envs=2",
            f"hydra.run.dir={run_dir}",
        ],
        capture_output=True,
        text=True,
        cwd=run_dir.parent,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return run_dir


def _frames(path: Path) -> np.ndarray:
    return iio.imread(path, index=None)


def test_evaluation_writes_episode_0_as_a_gif_with_t_plus_1_frames(trained_run):
    frames = _frames(trained_run / VIDEO_GIF)
    steps = EnvConfig(episode_length_s=EPISODE_S).num_steps
    assert frames.shape[0] == steps + 1 and frames.dtype == np.uint8 and frames.shape[-1] == 3
    assert (frames[0] != frames[-1]).any()


def test_the_cli_replays_the_evaluations_episode_exactly(trained_run, tmp_path):
    out = tmp_path / "episode0.gif"
    done = _cli(f"checkpoint={trained_run}", "episode=0", f"out={out}")
    assert done.returncode == 0, done.stderr[-3000:]
    assert np.array_equal(_frames(out), _frames(trained_run / VIDEO_GIF))  # same episode, same frames
    other = tmp_path / "episode3.gif"  # the second round of 2 environments, environment 1
    assert _cli(f"checkpoint={trained_run}", "episode=3", f"out={other}").returncode == 0
    assert not np.array_equal(_frames(other), _frames(out))


def test_the_cli_writes_an_mp4(trained_run, tmp_path):
    out = tmp_path / "episode1.mp4"
    done = _cli(f"checkpoint={trained_run}", "episode=1", "fps=8", f"out={out}")
    assert done.returncode == 0, done.stderr[-3000:]
    frames = iio.imread(out, index=None, plugin="FFMPEG")
    assert frames.shape[0] == EnvConfig(episode_length_s=EPISODE_S).num_steps + 1 and frames.shape[-1] == 3


@pytest.mark.parametrize(
    "args,message",
    [
        (["episode=4"], "episode = 4 is not allowed; the evaluation has episodes 0..3"),
        (["out=video.avi"], "out = 'video.avi' is not allowed; expected a file ending in .gif or .mp4"),
        (["fps=0"], "fps = 0 is not allowed; expected an integer >= 1"),
        (["speed=2"], "unknown argument(s) ['speed']"),
    ],
)
def test_bad_cli_values_are_named(trained_run, tmp_path, args, message):
    out = [a for a in args if a.startswith("out=")] or [f"out={tmp_path / 'v.gif'}"]
    args = [a for a in args if not a.startswith("out=")]
    done = _cli(f"checkpoint={trained_run}", *args, *out)
    assert done.returncode != 0 and message in done.stderr, done.stderr[-2000:]
    assert not (tmp_path / "v.gif").exists()


def test_a_gpu_runs_checkpoint_is_refused_without_cuda_and_replayed_with_device_cpu(trained_run, tmp_path):
    """A checkpoint whose run trained on device=cuda, on a machine without CUDA: refused in one line
    that names the device, and replayed on the CPU with device=cpu."""
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA: the checkpoint would replay on it")
    from uam_torchrl.checkpoint import load_checkpoint

    state = load_checkpoint(trained_run)
    state["config"]["device"] = "cuda"
    checkpoint = tmp_path / "cuda_run.pt"
    torch.save(state, checkpoint)
    refused = _cli(f"checkpoint={checkpoint}", f"out={tmp_path / 'refused.gif'}")
    assert refused.returncode == 2, refused.stderr[-2000:]
    assert refused.stderr.strip().splitlines() == [
        "python -m uam_torchrl.render: error: " + refused.stderr.split("error: ", 1)[1].strip()
    ]
    assert "error: device = 'cuda' is not allowed here" in refused.stderr, refused.stderr
    assert not (tmp_path / "refused.gif").exists()
    out = tmp_path / "on_cpu.gif"
    done = _cli(f"checkpoint={checkpoint}", "device=cpu", f"out={out}")
    assert done.returncode == 0, done.stderr[-3000:]
    assert np.array_equal(_frames(out), _frames(trained_run / VIDEO_GIF))  # the CPU run's own episode


def test_an_existing_video_is_never_overwritten(trained_run, tmp_path):
    out = tmp_path / "taken.gif"
    out.write_bytes(b"mine")
    done = _cli(f"checkpoint={trained_run}", f"out={out}")
    assert done.returncode != 0 and "exists already" in done.stderr
    assert out.read_bytes() == b"mine"


def test_frames_of_two_different_steps_differ():
    env = UAMEnv(EnvConfig(episode_length_s=EPISODE_S), num_envs=1, seed=0)
    renderer = FrameRenderer(env)
    first = env.reset()
    action = first.clone().set(("agents", "action"), env.full_action_spec["agents", "action"].rand())
    second = env.step(action)["next"]
    a, b = renderer.frame(snapshot(env, first)), renderer.frame(snapshot(env, second, first))
    assert a.shape == b.shape and a.dtype == np.uint8 and (a != b).any()
    assert np.array_equal(renderer.frame(snapshot(env, first)), a)  # redrawing a step gives the same frame


def test_write_video_refuses_bad_frames_rate(tmp_path):
    with pytest.raises(ValueError, match="fps = 2.5 is not allowed"):
        write_video(tmp_path / "x.gif", [np.zeros((8, 8, 3), np.uint8)], fps=2.5)


def test_a_large_fleet_is_drawn_without_a_label_per_aircraft():
    from uam_torchrl.render import LABELLED_AIRCRAFT

    env = UAMEnv(EnvConfig(episode_length_s=EPISODE_S, num_agents=LABELLED_AIRCRAFT + 1), num_envs=1, seed=0)
    renderer = FrameRenderer(env)
    assert renderer.seat_labels == [] and len(renderer.queue_labels) == env.num_vertiports  # 5 pads: labelled
    frame = renderer.frame(snapshot(env, env.reset()))
    assert frame.dtype == np.uint8 and frame.shape[-1] == 3
    assert "seats taken" in renderer.title.get_text() and "waiting" not in renderer.title.get_text()
    small = FrameRenderer(UAMEnv(EnvConfig(episode_length_s=EPISODE_S), num_envs=1, seed=0))
    assert len(small.seat_labels) == 10 and "seats taken" not in small.title.get_text()
