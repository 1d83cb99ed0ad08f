"""Pictures of the patrol: frames of the map with every drone's footprint, and GIFs.

Frames are drawn with Pillow (fast enough for 1,000-frame animations); the "human" mode
shows them in a matplotlib window. The map is drawn as seen from above with high y at the
top, coloured by the current relevance ``M_t / max(R)``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from swarm_patrol.atomic import atomic_write
from swarm_patrol.config import EnvConfig

#: Drone colours (matplotlib's tab10), cycled for N > 10.
DRONE_COLOURS = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)  # fmt: skip


def _colormap(name: str = "viridis") -> np.ndarray:
    import matplotlib

    return (matplotlib.colormaps[name](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


class Renderer:
    """Draws frames for one configuration; keeps a window open in "human" mode."""

    def __init__(self, config: EnvConfig, pixels: int = 480, fps: int = 10) -> None:
        rows, cols = config.map_shape
        self.config = config
        self.scale = max(1, round(pixels / max(rows, cols)))
        self.fps = fps
        self._lut = _colormap()
        self._figure = None
        self._image = None

    def frame(self, values: np.ndarray, footprints: np.ndarray, states: np.ndarray) -> np.ndarray:
        """An RGB frame ``(H, W, 3)`` uint8.

        Args:
            values: ``(m, n)`` map in [0, 1] to colour.
            footprints: ``(N, 4, 2)`` ground corners, metres.
            states: ``(N, 6)`` drone states (x, y, z, psi, ...).
        """
        from PIL import Image, ImageDraw

        cfg = self.config
        level = np.clip(np.asarray(values) * 255.0, 0, 255).astype(np.uint8)
        rgb = self._lut[level[::-1]]  # row 0 (low y) at the bottom
        rgb = np.repeat(np.repeat(rgb, self.scale, axis=0), self.scale, axis=1)
        image = Image.fromarray(rgb)
        draw = ImageDraw.Draw(image)
        height_px, width_px = rgb.shape[:2]
        sx, sy = width_px / cfg.width, height_px / cfg.height

        def to_pixels(points: np.ndarray) -> list[tuple[float, float]]:
            return [(float(x * sx), float(height_px - y * sy)) for x, y in points]

        radius = max(3, self.scale)
        for i, (corners, state) in enumerate(zip(footprints, states, strict=True)):
            colour = DRONE_COLOURS[i % len(DRONE_COLOURS)]
            draw.polygon(to_pixels(corners), outline=colour, width=2)
            ((px, py),) = to_pixels(state[None, :2])
            heading = (np.cos(state[3]), np.sin(state[3]))
            tip = (px + 2.5 * radius * heading[0], py - 2.5 * radius * heading[1])
            draw.line([(px, py), tip], fill=(255, 255, 255), width=2)
            draw.ellipse(
                [px - radius, py - radius, px + radius, py + radius],
                fill=colour,
                outline=(255, 255, 255),
            )
        return np.asarray(image)

    def show(self, frame: np.ndarray) -> None:
        """Show a frame in a matplotlib window (non-blocking)."""
        import matplotlib.pyplot as plt

        if self._figure is None:
            self._figure, ax = plt.subplots(figsize=(6, 6))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
            self._figure.tight_layout()
        else:
            self._image.set_data(frame)
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None


def write_gif(frames: Iterable[np.ndarray], path: str | os.PathLike[str], fps: int = 10) -> Path:
    """Write frames to an animated GIF, atomically (a temporary file, then a rename)."""
    from PIL import Image

    images = [Image.fromarray(np.asarray(f)) for f in frames]
    if not images:
        raise ValueError("write_gif needs at least one frame")
    # One shared palette from the first frame: fast and stable across frames.
    palette = images[0].quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    quantised = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    path = Path(path)
    with atomic_write(path) as handle:
        quantised[0].save(
            handle,
            format="GIF",
            save_all=True,
            append_images=quantised[1:],
            duration=max(20, round(1000 / fps)),
            loop=0,
        )
    return path


Policy = Callable[[dict[str, np.ndarray], dict[str, dict[str, Any]]], dict[str, int]]


def record_episode(
    env: Any,
    policy: Policy | None,
    path: str | os.PathLike[str],
    *,
    seed: int | None = None,
    steps: int | None = None,
    fps: int = 10,
    options: dict[str, Any] | None = None,
) -> Path:
    """Run one episode of an ``rgb_array`` env with a policy and write it as a GIF.

    Args:
        env: a :class:`~swarm_patrol.env.SwarmPatrolEnv` made with ``render_mode="rgb_array"``.
        policy: ``policy(observations, infos) -> actions``; None samples random actions.
        path: the GIF to write.
        seed: reset seed.
        steps: at most this many steps (default: the whole episode).
        fps: frames per second of the animation.
        options: reset options (map, states).
    """
    if env.render_mode != "rgb_array":
        raise ValueError(f"record_episode needs render_mode='rgb_array', got {env.render_mode!r}")
    observations, infos = env.reset(seed=seed, options=options)
    frames = [env.render()]
    count = 0
    while env.agents and (steps is None or count < steps):
        if policy is None:
            actions = {a: env.action_space(a).sample() for a in env.agents}
        else:
            actions = policy(observations, infos)
        observations, _, _, _, infos = env.step(actions)
        frames.append(env.render())
        count += 1
    return write_gif(frames, path, fps=fps)


def record_policy_gif(
    checkpoint: str | os.PathLike[str],
    path: str | os.PathLike[str],
    *,
    seed: int = 0,
    map_seed: int | None = None,
    fps: int = 20,
    **env_options: Any,
) -> Path:
    """A GIF of a checkpoint policy (``load_policy``) flying in its own saved env config
    (``env_options`` override fields, e.g. ``max_cycles``), on map ``map_seed``."""
    import swarm_patrol
    from swarm_patrol.agents import load_policy

    policy = load_policy(checkpoint)
    options = {k: v for k, v in policy.env_config.items() if k != "max_cycles"} | env_options
    env = swarm_patrol.parallel_env(render_mode="rgb_array", **options)
    reset = {"map_seed": map_seed} if map_seed is not None else None
    return record_episode(env, policy, path, seed=seed, options=reset, fps=fps)
