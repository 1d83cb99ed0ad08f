"""Pictures of the patrol: frames of the map with every drone's footprint, and GIFs.

Frames are drawn with Pillow (fast enough for 1,000-frame animations); the "human" mode
shows them in a matplotlib window. The map is drawn as seen from above with high y at the
top, coloured by the current relevance ``M_t / max(R)``, with a heads-up line, a colour
bar and, in dynamic mode, S over time (:class:`Renderer`).
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from swarm_patrol.atomic import atomic_write
from swarm_patrol.config import EnvConfig

#: Drone colours (matplotlib's tab10 without its red, which the no-fly zones have),
#: cycled for N > 9.
DRONE_COLOURS = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75),
    (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)  # fmt: skip


def _colormap(name: str = "viridis") -> np.ndarray:
    import matplotlib

    return (matplotlib.colormaps[name](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


@dataclasses.dataclass(frozen=True)
class HeadsUp:
    """What the heads-up line of a frame says.

    Attributes:
        step: Steps taken this episode.
        score: The coverage score S (dynamic mode), else None.
        ctor: Each drone's CTOR on the current map.
    """

    step: int
    score: float | None
    ctor: tuple[float, ...]


#: Positions of each drone's trail (its last this many steps).
TRAIL = 60
#: Layout in pixels: the heads-up line's height, the colour bar's width (with labels) and
#: the S-over-time panel's width (dynamic mode).
HUD_HEIGHT, BAR_WIDTH, PANEL_WIDTH = 26, 52, 230
#: Colours: background, no-fly zones, the boundary, text.
BACKGROUND, ZONE, BOUNDARY, TEXT = (24, 24, 28), (230, 40, 40), (255, 255, 255), (235, 235, 235)


class Renderer:
    """Draws frames for one configuration; keeps a window open in "human" mode.

    A frame holds, from the top: a heads-up line (step, S in dynamic mode, each drone's
    CTOR in its colour), then the map coloured by ``M_t / max(R)`` with the boundary, the
    no-fly zones, each drone's trail, footprint and heading, and beside it a colour bar
    and, in dynamic mode, S over the episode so far. :meth:`reset` starts a new episode's
    trails and curve.
    """

    def __init__(self, config: EnvConfig, pixels: int = 480, fps: int = 10) -> None:
        rows, cols = config.map_shape
        self.config = config
        self.scale = max(1, round(pixels / max(rows, cols)))
        self.fps = fps
        self._lut = _colormap()
        self._background = None
        self._figure = None
        self._image = None
        self.reset()

    def reset(self, config: EnvConfig | None = None) -> None:
        """Forget the trails and the S curve (a new episode), and draw the airspace of
        ``config`` (the episode's zones) from now on, if given."""
        if config is not None:
            self.config = config
        self._trails: list[list[tuple[float, float]]] = []
        self._scores: list[tuple[int, float]] = []  # (step, S) of the frames drawn

    def frame(
        self,
        values: np.ndarray,
        footprints: np.ndarray,
        states: np.ndarray,
        heads_up: HeadsUp | None = None,
    ) -> np.ndarray:
        """An RGB frame ``(H, W, 3)`` uint8.

        Args:
            values: ``(m, n)`` map in [0, 1] to colour.
            footprints: ``(N, 4, 2)`` ground corners, metres.
            states: ``(N, 6)`` drone states (x, y, z, psi, ...).
            heads_up: The line above the map (None: a frame of the map alone, no trails).
        """

        area = self._area(values, footprints, states, trails=heads_up is not None)
        if heads_up is None:
            return np.asarray(area)
        if heads_up.score is not None:  # one point per step drawn, if one is drawn twice
            self._scores = [p for p in self._scores if p[0] < heads_up.step]
            self._scores.append((heads_up.step, heads_up.score))
        if self._background is None:  # the colour bar and the panel's axes never change
            self._background = self._layout(area.width, area.height)
        canvas = self._background.copy()
        canvas.paste(area, (0, HUD_HEIGHT))
        if self.config.mode == "dynamic":
            self._score_curve(canvas, area.width + BAR_WIDTH, area.height)
        self._heads_up(canvas, heads_up)
        return np.asarray(canvas)

    def _layout(self, side_w: int, side_h: int) -> Any:
        """The frame without the map, the curve and the heads-up line."""
        from PIL import Image

        dynamic = self.config.mode == "dynamic"
        width = side_w + BAR_WIDTH + (PANEL_WIDTH if dynamic else 0)
        canvas = Image.new("RGB", (width, side_h + HUD_HEIGHT), BACKGROUND)
        self._colour_bar(canvas, side_w, side_h)
        if dynamic:
            self._score_axes(canvas, side_w + BAR_WIDTH, side_h)
        return canvas

    def _area(self, values: np.ndarray, footprints: np.ndarray, states: np.ndarray, trails: bool):
        """The map with the airspace, trails, footprints and drones, as a PIL image."""
        from PIL import Image, ImageDraw

        cfg = self.config
        level = np.clip(np.asarray(values) * 255.0, 0, 255).astype(np.uint8)
        rgb = self._lut[level]
        space = cfg.airspace
        if space is not None:  # outside the boundary: dimmed
            inside = space.inside_boundary(cfg.width, cfg.height, cfg.map_shape)
            rgb = np.where(inside[..., None], rgb, (rgb * 0.3).astype(np.uint8))
        rgb = rgb[::-1]  # row 0 (low y) at the bottom
        rgb = np.repeat(np.repeat(rgb, self.scale, axis=0), self.scale, axis=1)
        image = Image.fromarray(np.ascontiguousarray(rgb))
        draw = ImageDraw.Draw(image, "RGBA")
        height_px, width_px = rgb.shape[:2]
        sx, sy = width_px / cfg.width, height_px / cfg.height

        def to_pixels(points) -> list[tuple[float, float]]:
            return [(float(x * sx), float(height_px - y * sy)) for x, y in points]

        for zone in cfg.no_fly:
            draw.polygon(to_pixels(zone), fill=(*ZONE, 90), outline=ZONE, width=2)
        if cfg.boundary is not None:
            draw.polygon(to_pixels(cfg.boundary), outline=BOUNDARY, width=2)
        if trails:
            self._draw_trails(draw, to_pixels(states[:, :2]))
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
        return image

    def _draw_trails(self, draw: Any, positions: list[tuple[float, float]]) -> None:
        """Add each drone's position to its trail and draw the last :data:`TRAIL` of them."""
        if len(self._trails) != len(positions):
            self._trails = [[] for _ in positions]
        for i, (trail, point) in enumerate(zip(self._trails, positions, strict=True)):
            trail.append(point)
            del trail[:-TRAIL]
            if len(trail) > 1:
                draw.line(trail, fill=(*DRONE_COLOURS[i % len(DRONE_COLOURS)], 200), width=2)

    def _colour_bar(self, canvas: Any, left: int, height: int) -> None:
        """A vertical bar of the map's colours, 1 at the top, with its labels."""
        from PIL import Image, ImageDraw

        ramp = self._lut[np.linspace(255, 0, height).astype(np.uint8)]
        bar = np.repeat(ramp[:, None, :], 12, axis=1)
        canvas.paste(Image.fromarray(np.ascontiguousarray(bar)), (left + 6, HUD_HEIGHT))
        draw = ImageDraw.Draw(canvas)
        font = _font(12)
        for value in (1.0, 0.5, 0.0):
            y = HUD_HEIGHT + (1.0 - value) * (height - 1)
            draw.text((left + 21, min(max(y - 6, HUD_HEIGHT), HUD_HEIGHT + height - 13)),
                      f"{value:g}", fill=TEXT, font=font)  # fmt: skip

    def _panel_box(self, left: int, height: int) -> tuple[int, int, int, int]:
        """The S panel's plot box (x0, y0, x1, y1): x over [0, episode length], y over [0, 1]."""
        return left + 34, HUD_HEIGHT + 20, left + PANEL_WIDTH - 10, HUD_HEIGHT + height - 24

    def _score_axes(self, canvas: Any, left: int, height: int) -> None:
        """The S panel's box, title and labels."""
        from PIL import ImageDraw

        draw = ImageDraw.Draw(canvas)
        font = _font(12)
        x0, y0, x1, y1 = self._panel_box(left, height)
        draw.rectangle([x0, y0, x1, y1], outline=(120, 120, 120))
        for value in (0.0, 0.5, 1.0):
            y = y1 - value * (y1 - y0)
            draw.text((left + 6, y - 6), f"{value:g}", fill=TEXT, font=font)
        draw.text((x0, y0 - 16), "coverage score S", fill=TEXT, font=font)
        draw.text((x0, y1 + 4), "0", fill=TEXT, font=font)
        draw.text((x1 - 30, y1 + 4), f"{self.config.episode_length}", fill=TEXT, font=font)

    def _score_curve(self, canvas: Any, left: int, height: int) -> None:
        """S at every step drawn so far."""
        from PIL import ImageDraw

        x0, y0, x1, y1 = self._panel_box(left, height)
        steps, scores = np.array(self._scores).T
        xs = x0 + steps / self.config.episode_length * (x1 - x0)
        ys = y1 - np.clip(scores, 0.0, 1.0) * (y1 - y0)
        points = list(zip(xs.tolist(), ys.tolist(), strict=True))
        draw = ImageDraw.Draw(canvas)
        draw.line(points if len(points) > 1 else points * 2, fill=TEXT, width=2)

    def _heads_up(self, canvas: Any, heads_up: HeadsUp) -> None:
        """The line above the map: step, S, and each drone's CTOR in its colour."""
        from PIL import ImageDraw

        draw = ImageDraw.Draw(canvas)
        font = _font(14)
        text = f"step {heads_up.step}"
        if heads_up.score is not None:
            text += f"   S {heads_up.score:.3f}"
        text += "   CTOR"
        draw.text((8, 5), text, fill=TEXT, font=font)
        x = 8 + draw.textlength(text, font=font) + 8
        for i, value in enumerate(heads_up.ctor):
            label = f"{value:.3f}"
            draw.text((x, 5), label, fill=DRONE_COLOURS[i % len(DRONE_COLOURS)], font=font)
            x += draw.textlength(label, font=font) + 8

    def show(self, frame: np.ndarray) -> None:
        """Show a frame in a matplotlib window (non-blocking)."""
        import matplotlib.pyplot as plt

        if self._figure is None:
            self._figure, ax = plt.subplots(figsize=(frame.shape[1] / 90, frame.shape[0] / 90))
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


@functools.cache
def _font(size: int) -> Any:
    """Pillow's default font at ``size`` pixels (its bitmap font where FreeType is missing)."""
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, ImportError, OSError):
        return ImageFont.load_default()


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
