"""A champion's episodes recorded in Gymnasium's own renderer, to a GIF or an MP4 file.

The writer is imageio (the `video` extra): GIF through its Pillow plugin, MP4 (H.264) through imageio-ffmpeg, whose
wheel ships an ffmpeg binary.
"""

from __future__ import annotations

import importlib
import os
import warnings
from pathlib import Path

import numpy as np

from evojax_rl.deploy import NumpyPolicy, play
from evojax_rl.policy import PolicySpec

# File suffix -> the pip packages its writer needs.
FORMATS = {".gif": ("imageio",), ".mp4": ("imageio", "imageio-ffmpeg")}


def check(path: Path) -> None:
    """ValueError with one line unless a video can be written to `path`: a .gif or .mp4 in an existing folder,
    with its writer installed."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"--video: {str(path)!r} has an unsupported format; allowed suffixes: {', '.join(FORMATS)}")
    if not path.parent.is_dir():
        raise ValueError(f"--video: {str(path.parent)!r} is not a folder")
    missing = []
    for package in FORMATS[suffix]:
        try:
            importlib.import_module(package.replace("-", "_"))
        except ImportError:
            missing.append(package)
    if missing:
        raise ValueError(f"--video: writing {suffix} needs {' and '.join(missing)}: pip install {' '.join(missing)} "
                         "(or, from the evojax-rl source folder, the `video` extra: pip install '.[video]')")


def record(path: Path, env_id: str, spec: PolicySpec, genome: np.ndarray, episodes: int,
           seed: int = 0) -> tuple[list[tuple[float, int]], float]:
    """Writes `episodes` episodes of the genome in `gymnasium.make(env_id, render_mode="rgb_array")` to `path`
    (.gif or .mp4, see `check`), one after another at the env's render rate.

    Episode i is reset with seed `seed + i`, as in `deploy.gym_returns`; each contributes its reset frame and one
    frame per step, at Gymnasium's render size. Returns ([(return, steps)] per episode, frames per second).
    """
    # Rendering to an array opens no window; without a display SDL would otherwise print an error probing for one.
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import gymnasium
    import imageio

    env = gymnasium.make(env_id, render_mode="rgb_array")
    fps = float(env.metadata["render_fps"])
    options = {
        ".gif": {"duration": 1000.0 / fps, "loop": 0},  # ms per frame (GIF keeps whole 10 ms); loop forever
        # H.264 in yuv420p needs even sizes only; imageio's default block of 16 would resize 600x400 to 608x400.
        ".mp4": {"fps": fps, "macro_block_size": 2},
    }[Path(path).suffix.lower()]
    writer = imageio.v2.get_writer(path, **options)
    policy = NumpyPolicy(spec, genome)
    try:
        with warnings.catch_warnings():
            # imageio-ffmpeg starts ffmpeg by fork and exec: the child runs no JAX code, so JAX's warning that a
            # fork may deadlock does not apply.
            warnings.filterwarnings("ignore", r"os\.fork\(\) was called", RuntimeWarning)
            played = [play(env, policy, seed + i, writer.append_data) for i in range(episodes)]
    finally:
        writer.close()
        env.close()
    return played, fps
