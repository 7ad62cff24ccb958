"""Drawing the simulator on its map: the report's figures, the PettingZoo adapter's ``render()`` and
episode videos all use the functions here.

    python -m uam_torchrl.render checkpoint=<run dir or .pt> [episode=0] [fps=4] out=<file.gif|file.mp4>
    python -m uam_torchrl.render city=<seed> out=<file.png>

writes one evaluation episode of a saved policy as a video: the episode ``episode`` of the
evaluation that ``eval.*`` of the checkpoint's config describes (same seed, same batching), so with
deterministic exploration it is exactly the episode whose numbers ``eval_episodes.csv`` holds. A
frame shows the pads with their queues, each aircraft coloured by state of charge with its seats
taken, a red ring where separation was lost in that step, and lost aircraft as grey crosses.
A GIF needs nothing beyond Pillow; an MP4 uses the ffmpeg that ``imageio-ffmpeg`` ships. The
second form draws generated city ``seed`` of env=cities (EnvConfig.cities: its pads and their
arrival rates), the map an environment of that seed flies.

The video's rule, so that it costs about the same at any fleet size (:class:`FrameRenderer`):
every step is a frame (T + 1 of them), the aircraft are one scatter artist per kind moved each
frame, and text, which costs ~1-5 ms per label per frame, is drawn per aircraft (its seats) only in
fleets of at most ``LABELLED_AIRCRAFT`` and per pad (its queue) only on maps of at most
``LABELLED_VERTIPORTS`` pads; beyond them the title gives the totals. Measured on 2 shared cores
(threads=1), 121 frames: 10 aircraft on the Dallas map ~3 s, 1 000 aircraft on 100 pads ~2 s (it
was 218 s with a label per aircraft and pad, 90 % of a 4-minute Monte Carlo run).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from uam_torchrl.env import GROUP, UAMEnv
from uam_torchrl.env import observation as observation_fields

VIDEO_SUFFIXES = (".gif", ".mp4")
GIF_COLORS = 64
# Text labels cost ~1-5 ms each per frame (1 000 aircraft on 100 pads: 218 s a video), so each
# aircraft's "j:seats/capacity" is drawn only in fleets up to this size, and each pad's queue only on
# maps up to LABELLED_VERTIPORTS pads; bigger ones show the totals in the title.
LABELLED_AIRCRAFT = 20
LABELLED_VERTIPORTS = 20


def draw_map(ax, vmap) -> None:
    """The vertiports (black squares, labelled by id) on axes in km about the map centre."""
    half = vmap.area_half_width_m / 1000
    xy_km = np.array([(v.x_m / 1000, v.y_m / 1000) for v in vmap.vertiports]).reshape(-1, 2)
    ax.scatter(
        xy_km[:, 0], xy_km[:, 1], marker="s", s=40 if len(xy_km) <= LABELLED_VERTIPORTS else 12, color="black", zorder=3
    )
    for v in vmap.vertiports:
        ax.annotate(
            f"{v.id}",
            (v.x_m / 1000, v.y_m / 1000),
            textcoords="offset points",
            xytext=(4, 4),
            fontsize=8 if len(xy_km) <= LABELLED_VERTIPORTS else 5,
            weight="bold",
        )
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal")


@dataclass(frozen=True)
class Snapshot:
    """What one frame shows of one environment at one step (numpy, SI units)."""

    step: int
    position_m: np.ndarray  # (J, 3)
    airborne: np.ndarray  # (J,) bool
    lost: np.ndarray  # (J,) bool
    state_of_charge: np.ndarray  # (J,) in [0, 1]
    seats_taken: np.ndarray  # (J,) int
    separation_lost: np.ndarray  # (J,) bool: separation lost in the step that led here
    queue: np.ndarray  # (N,) passengers waiting at each pad
    passengers_served: int
    vertiport_map: object = None  # the map it flies (per-environment maps: its city), drawn behind it


def snapshot(env: UAMEnv, out, previous=None, index: int = 0) -> Snapshot:
    """The frame content of environment ``index`` from one of ``env``'s output tensordicts (batch
    (num_envs,)); ``previous`` is the output before it (None at reset), for what changed in the step."""
    obs_layout, state_layout = env.obs_layout, env.state_layout
    observation = out[GROUP, "observation"][index].cpu().numpy()
    state = out["state"][index].cpu().numpy()
    info = out[GROUP, "info"][index]
    separation = info["separation_losses"].cpu().numpy()
    if previous is not None:
        separation = separation - previous[GROUP, "info", "separation_losses"][index].cpu().numpy()
    seats_taken = observation_fields.seats_taken(env, out[GROUP, "observation"][index]).cpu().numpy()
    time_left = float(state[state_layout["time_left"]][0])
    return Snapshot(
        step=round((1.0 - time_left) * env.num_steps),
        position_m=info["position_m"].cpu().numpy(),
        airborne=observation[:, obs_layout["airborne"]][:, 0] > 0.5,
        lost=info["lost"].cpu().numpy() > 0.5,
        state_of_charge=observation[:, obs_layout["energy"]][:, 0],
        seats_taken=seats_taken.round().astype(int),
        separation_lost=separation > 0,
        queue=np.rint(state[state_layout["queue_length"]] * env.config.demand.queue_capacity).astype(int),
        passengers_served=int(round(float(out["info", "passengers_served"][index]))),
        vertiport_map=env.map_of(index),
    )


class FrameRenderer:
    """Draws :class:`Snapshot` s of one env's map as H×W×3 uint8 frames; the artists are made once
    and moved each frame (a video of 121 frames takes a few seconds, 10 aircraft or 1 000).

    Aircraft are four scatter artists (flying, parked, lost, lost separation), whatever the fleet;
    their markers shrink as the fleet grows beyond ``LABELLED_AIRCRAFT`` (area ∝ 1/J, no edges). Text
    per aircraft (its seats) is drawn only for fleets of at most ``LABELLED_AIRCRAFT``, text per pad
    (its queue) only on maps of at most ``LABELLED_VERTIPORTS`` pads; otherwise the title gives the
    seats taken and the passengers waiting in all.
    """

    def __init__(self, env: UAMEnv, *, size_px: int = 480, dpi: int = 100, vertiport_map=None):
        self.env = env
        vmap = env.map_of(0) if vertiport_map is None else vertiport_map  # per-environment maps: the one drawn
        self.vertiport_map = vmap
        self.labelled_aircraft = env.num_agents <= LABELLED_AIRCRAFT
        self.labelled_vertiports = vmap.num_vertiports <= LABELLED_VERTIPORTS
        scale = min(1.0, (LABELLED_AIRCRAFT / env.num_agents) ** 0.5)  # marker area ∝ 1/J beyond the labels
        self.figure = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        ax = self.axes = self.figure.add_axes((0.08, 0.07, 0.78, 0.84))
        draw_map(ax, vmap)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("km", fontsize=7)
        # Everything that changes is "animated": drawn over a saved background each frame (blitting).
        moving = dict(animated=True, zorder=5)
        colors = dict(c=np.zeros(0), cmap="RdYlGn", vmin=0.0, vmax=1.0, edgecolors="black", linewidths=0.6, **moving)
        if not self.labelled_aircraft:  # small markers: no black edge (half a scatter's drawing time)
            colors["linewidths"] = 0.0
        self.flying = ax.scatter([], [], marker="^", s=70 * scale, **colors)
        self.parked = ax.scatter([], [], marker="o", s=35 * scale, **colors)
        self.lost = ax.scatter([], [], marker="x", s=50 * scale, color="gray", **moving)
        self.rings = ax.scatter(
            [], [], marker="o", s=260 * scale, facecolors="none", edgecolors="red", linewidths=1.2, **moving
        )
        self.queue_labels = [
            ax.annotate(
                "",
                (v.x_m / 1000, v.y_m / 1000),
                textcoords="offset points",
                xytext=(4, -11),
                fontsize=7,
                color="dimgray",
                **moving,
            )
            for v in (vmap.vertiports if self.labelled_vertiports else ())
        ]
        self.seat_labels = [
            ax.annotate("", (0, 0), textcoords="offset points", xytext=(5, 3), fontsize=6, **moving)
            for _ in range(env.num_agents if self.labelled_aircraft else 0)
        ]
        self.title = self.figure.text(0.47, 0.95, "", ha="center", fontsize=8, **moving)
        colorbar_axes = self.figure.add_axes((0.88, 0.07, 0.025, 0.84))
        self.figure.colorbar(self.flying, cax=colorbar_axes).set_label("state of charge", fontsize=7)
        colorbar_axes.tick_params(labelsize=6)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.figure.bbox)
        self.moving = [
            self.rings,
            self.parked,
            self.flying,
            self.lost,
            *self.queue_labels,
            *self.seat_labels,
            self.title,
        ]

    def frame(self, snap: Snapshot) -> np.ndarray:
        xy_km = snap.position_m[:, :2] / 1000
        for artist, chosen in ((self.flying, snap.airborne & ~snap.lost), (self.parked, ~snap.airborne & ~snap.lost)):
            artist.set_offsets(xy_km[chosen].reshape(-1, 2))
            artist.set_array(snap.state_of_charge[chosen])
        self.lost.set_offsets(xy_km[snap.lost].reshape(-1, 2))
        self.rings.set_offsets(xy_km[snap.separation_lost & ~snap.lost].reshape(-1, 2))
        for j, label in enumerate(self.seat_labels):
            label.xy = tuple(xy_km[j])
            label.set_text(f"{j}:{snap.seats_taken[j]}/{self.env.num_seats}")
        for label, waiting in zip(self.queue_labels, snap.queue):
            label.set_text(f"{waiting} waiting")
        totals = ""
        if not self.labelled_aircraft:
            totals += f", {int(snap.seats_taken.sum())} seats taken"
        if not self.labelled_vertiports:
            totals += f", {int(snap.queue.sum())} waiting"
        self.title.set_text(
            f"step {snap.step}/{self.env.num_steps} ({snap.step * self.env.config.dt_s / 60:.1f} min), "
            f"{snap.passengers_served} served{totals}"
        )
        self.canvas.restore_region(self.background)
        for artist in self.moving:
            self.figure.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self.figure.clear()


def episode_snapshots(env: UAMEnv, rollout, index: int) -> list[Snapshot]:
    """Steps 0 (after reset) … T of environment ``index`` of a rollout of shape (num_envs, T)."""
    outputs = [rollout[:, 0]] + [rollout["next"][:, t] for t in range(rollout.shape[1])]
    return [snapshot(env, out, outputs[t - 1] if t else None, index) for t, out in enumerate(outputs)]


def check_video_target(path: str | Path, fps) -> Path:
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"out = {str(path)!r} is not allowed; expected a file ending in {' or '.join(VIDEO_SUFFIXES)}")
    if not isinstance(fps, int) or isinstance(fps, bool) or fps < 1:
        raise ValueError(f"fps = {fps!r} is not allowed; expected an integer >= 1")
    return path


def write_video(path: str | Path, frames: list[np.ndarray], fps: int = 4) -> Path:
    """Write ``frames`` to ``path`` (.gif with Pillow, .mp4 with imageio-ffmpeg's ffmpeg)."""
    import imageio.v3 as iio

    path = check_video_target(path, fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")  # written whole, then renamed: never a half video
    try:
        if path.suffix.lower() == ".gif":
            _write_gif(tmp, frames, fps)
        else:
            iio.imwrite(tmp, np.stack(frames), extension=".mp4", plugin="FFMPEG", fps=fps, macro_block_size=1)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _write_gif(path: Path, frames: list[np.ndarray], fps: int, colors: int = GIF_COLORS) -> None:
    """One palette for the whole video, taken from a sample of 4-5 of its frames: a frame is mostly white
    map, so 64 colours keep every marker and label, and the file is about a third of a GIF with a
    palette per frame (about 0.4 MB for an hour's 121 frames)."""
    from PIL import Image

    sample = np.concatenate(frames[:: max(1, len(frames) // 4)][:5], axis=0)
    palette = Image.fromarray(sample).quantize(colors=colors, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(frame).quantize(palette=palette, dither=Image.Dither.NONE) for frame in frames]
    images[0].save(
        path, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0, optimize=True
    )


def render_episode(
    env: UAMEnv, snapshots: list[Snapshot], path: str | Path, fps: int = 4, progress: bool = False
) -> Path:
    renderer = FrameRenderer(env, vertiport_map=snapshots[0].vertiport_map if snapshots else None)
    if progress:
        from tqdm import tqdm

        snapshots = tqdm(snapshots, desc=f"frames of {Path(path).name}", unit="frame")
    frames = [renderer.frame(snap) for snap in snapshots]
    renderer.close()
    return write_video(path, frames, fps)


def evaluation_episode(checkpoint_path: str | Path, episode: int = 0, device: str | None = None):
    """(env, snapshots) of evaluation episode ``episode`` of a saved policy, replayed as evaluation
    ran it: the checkpoint's ``eval`` settings, its seed and its batching of episodes; on ``device``
    instead of the run's (a run trained on a GPU, replayed on a CPU: the episodes differ, as a CUDA
    generator draws other numbers than the CPU's)."""
    import math
    from contextlib import closing

    from uam_torchrl.policy import load_policy
    from uam_torchrl.rollouts import evaluation_rollouts

    loaded = load_policy(checkpoint_path, overrides=None if device is None else {"device": device})
    run = loaded.run
    if isinstance(episode, bool) or not isinstance(episode, int) or not 0 <= episode < run.eval.episodes:
        raise ValueError(
            f"episode = {episode!r} is not allowed; the evaluation has episodes 0..{run.eval.episodes - 1}"
        )
    num_envs = min(run.eval.num_envs, run.eval.episodes)
    wanted_round, index = divmod(episode, num_envs)
    with closing(evaluation_rollouts(loaded.policy, run.env.evaluated(), run.eval, run.device)) as rounds:
        for k, (env, rollout) in enumerate(rounds):
            if k == wanted_round:
                return env, episode_snapshots(env, rollout, index)
    raise AssertionError(f"evaluation ran fewer than {math.ceil(run.eval.episodes / num_envs)} rounds")


def main(argv: list[str]) -> None:
    from omegaconf import OmegaConf

    from uam_torchrl.errors import refuse

    overrides = OmegaConf.to_container(OmegaConf.from_dotlist(argv))
    usage = (
        "usage: python -m uam_torchrl.render checkpoint=<run dir or .pt file> [episode=0] [fps=4] "
        "[device=<the run's>] out=<file.gif|file.mp4>"
    )
    if "city" in overrides:
        _draw_city(overrides, usage="usage: python -m uam_torchrl.render city=<seed> out=<file.png>")
        return
    unknown = sorted(set(overrides) - {"checkpoint", "episode", "out", "fps", "device"})
    if unknown or "checkpoint" not in overrides or "out" not in overrides:
        refuse(
            "python -m uam_torchrl.render", ValueError(f"unknown argument(s) {unknown}; {usage}" if unknown else usage)
        )
    out, fps = Path(str(overrides["out"])), overrides.get("fps", 4)
    if out.exists():
        refuse(
            "python -m uam_torchrl.render",
            FileExistsError(f"{out} exists already; choose another out=<file> (results are never overwritten)"),
        )
    try:
        check_video_target(out, fps)  # before the episode is replayed
        checkpoint, device = Path(str(overrides["checkpoint"])), overrides.get("device")
        env, snapshots = evaluation_episode(checkpoint, overrides.get("episode", 0), device)
        render_episode(env, snapshots, out, fps, progress=True)
    except (ValueError, OSError) as error:  # CheckpointError, a bad argument, a missing file: one line, exit 2
        refuse("python -m uam_torchrl.render", error)
    print(f"wrote {out} ({len(snapshots)} frames)")


def draw_city(seed: int, out: str | Path) -> Path:
    """Generated city ``seed`` of env=cities' distribution (EnvConfig.cities' defaults), its pads
    labelled by id and arrival rate, as a PNG at ``out`` (never over an existing file)."""
    from uam_torchrl.env.config import CitiesConfig
    from uam_torchrl.env.world import city_map
    from uam_torchrl.rundir import atomic_write

    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists already; choose another out=<file> (results are never overwritten)")
    if out.suffix != ".png":
        raise ValueError(f"out = {str(out)!r} is not allowed; expected a .png file")
    vertiport_map = city_map(seed, CitiesConfig(enabled=True))
    figure = Figure(figsize=(4.8, 4.8), dpi=100)
    canvas = FigureCanvasAgg(figure)
    ax = figure.add_axes((0.1, 0.08, 0.85, 0.84))
    draw_map(ax, vertiport_map)
    for v in vertiport_map.vertiports:
        ax.annotate(
            f"{v.arrivals_per_h:.0f}/h",
            (v.x_m / 1000, v.y_m / 1000),
            textcoords="offset points",
            xytext=(4, -10),
            fontsize=7,
            color="dimgray",
        )
    ax.set_xlabel("km", fontsize=7)
    ax.set_title(f"{vertiport_map.name}: {vertiport_map.num_vertiports} pads", fontsize=8)
    atomic_write(out, canvas.print_png)
    return out


def _draw_city(overrides: dict, usage: str) -> None:
    from uam_torchrl.errors import refuse

    unknown = sorted(set(overrides) - {"city", "out"})
    seed = overrides.get("city")
    if unknown or "out" not in overrides:
        refuse(
            "python -m uam_torchrl.render", ValueError(f"unknown argument(s) {unknown}; {usage}" if unknown else usage)
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        refuse("python -m uam_torchrl.render", ValueError(f"city = {seed!r} is not allowed; expected a seed >= 0"))
    try:
        path = draw_city(seed, str(overrides["out"]))
    except (ValueError, OSError) as error:
        refuse("python -m uam_torchrl.render", error)
    print(f"wrote {path}")


if __name__ == "__main__":
    main(sys.argv[1:])
