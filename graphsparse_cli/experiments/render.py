"""Images and videos of episodes (the paper's Fig. 1 panels), written with OpenCV.

Panels are the agent's own frame (:func:`graphsparse_cli.explore.render.render_frame`) upscaled by
nearest neighbour, under a caption strip naming the pruner, coverage and graph size.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from graphsparse_cli.config import SimConfig
from graphsparse_cli.episode import Episode, run_episode
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.experiments.results import publish, temp_path, write_bytes_new
from graphsparse_cli.explore.render import render_world
from graphsparse_cli.sim.world import make_world

CAPTION_PX = 30


def panel(frame_rgb: np.ndarray, caption: str, scale: int) -> np.ndarray:
    """BGR image: the frame upscaled ``scale`` times under a one-line caption."""
    h, w = frame_rgb.shape[:2]
    big = cv2.resize(frame_rgb, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
    strip = np.full((CAPTION_PX, w * scale, 3), 255, dtype=np.uint8)
    font_scale = 0.45 if scale == 1 else 0.6
    cv2.putText(strip, caption, (6, CAPTION_PX - 10), cv2.FONT_HERSHEY_SIMPLEX, font_scale, (0, 0, 0), 1, cv2.LINE_AA)
    return cv2.cvtColor(np.vstack([strip, big]), cv2.COLOR_RGB2BGR)


def write_png(image_bgr: np.ndarray, path: Path) -> None:
    ok, data = cv2.imencode(".png", image_bgr)
    if not ok:
        raise RuntimeError(f"PNG encoding failed for {path}")
    write_bytes_new(data.tobytes(), path)


class VideoRecorder:
    """Collects one panel per timestep into an MP4 (mp4v), published atomically on close."""

    def __init__(self, path: Path, size: tuple[int, int], scale: int, label: str, fps: float = 10.0) -> None:
        self.path = path
        self.tmp = temp_path(path)
        self.scale = scale
        self.label = label
        w, h = size
        fourcc = cv2.VideoWriter_fourcc(*"mp4v")
        self.writer = cv2.VideoWriter(str(self.tmp), fourcc, fps, (w * scale, h * scale + CAPTION_PX))
        if not self.writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write MP4 video to {path}")

    def __call__(self, ep: Episode) -> None:
        ex = ep.explorer
        caption = f"{self.label}  move {ex.moves}  coverage {100 * ex.coverage:.1f}%  nodes {ex.tree.n_alive}"
        self.writer.write(panel(ep.frame(), caption, self.scale))

    def close(self) -> None:
        self.writer.release()
        publish(self.tmp, self.path)


def render_episode_files(
    config: SimConfig, pruners: list[str], seed: int, out: Path, scale: int, video: bool, checkpoint: str | None = None
) -> list[tuple[Path, dict | None]]:
    """Write ``world`` and one final-state PNG (and MP4) per pruner; returns (path, row) pairs.
    ``checkpoint`` is the learned pruner's (None: the shipped one).

    Refuses (FileExistsError) before running anything if a target file exists.
    """
    stem = f"{config.world.density.value}-seed{seed}-moves{config.episode.max_moves}"
    targets = {"world": out / f"{stem}-world.png"}
    for name in pruners:
        targets[name] = out / f"{stem}-{name}.png"
        if video:
            targets[name + ".mp4"] = out / f"{stem}-{name}.mp4"
    for path in targets.values():
        if path.exists():
            raise FileExistsError(0, "exists", str(path))
    out.mkdir(parents=True, exist_ok=True)
    world = make_world(seed, config.world)
    written: list[tuple[Path, dict | None]] = []
    write_png(panel(render_world(world.obstacles, world.start), f"world {stem}", scale), targets["world"])
    written.append((targets["world"], None))
    size = (config.world.size, config.world.size)
    for name in pruners:
        recorder = VideoRecorder(targets[name + ".mp4"], size, scale, name) if video else None
        captured: dict[str, np.ndarray] = {}

        def keep_last(ep: Episode, recorder: VideoRecorder | None = recorder) -> None:
            if recorder is not None:
                recorder(ep)
            if ep.done:
                captured["frame"] = ep.frame()

        result = run_episode(config, make_pruner(name, checkpoint), seed, on_timestep=keep_last)
        row = result.row
        caption = f"{name}: coverage {row['coverage_pct']:.1f}%, {row['nodes_end']} nodes, {row['moves']} moves"
        write_png(panel(captured["frame"], caption, scale), targets[name])
        written.append((targets[name], row))
        if recorder is not None:
            recorder.close()
            written.append((targets[name + ".mp4"], row))
    return written
