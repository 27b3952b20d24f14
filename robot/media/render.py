"""Pictures of the robot itself: the rig's links (robot/rig/rig_model.py) moved by a joint trajectory — a
retargeted song, or a simulator's 1 kHz truth — rendered offscreen by MuJoCo into a GIF (Pillow) or an MP4
(ffmpeg). The robot faces the camera, a little from its left; a light and a floor make the motion readable.
Offscreen rendering needs OpenGL without a screen: EGL (the default here) or OSMesa (`MUJOCO_GL`).
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
from midi_dancer.errors import MidiDancerError

from ..output_file import check_video, replacing
from ..rig import Rig
from ..rig.rig_model import require_physics, rig_mjcf

GIF_FRAME_MS = 40  # GIF stores centiseconds: 40 ms (25 frames/s) is exact
MP4_FPS = 30


def _scene(waist_m: float) -> str:
    """A floor, a light and a pedestal up to the waist joints, for the MJCF's worldbody."""
    return ('<visual><headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5"/></visual><worldbody>'
            '<geom type="plane" size="1.5 1.5 0.01" rgba="0.86 0.86 0.84 1"/>'
            '<light pos="0.6 -1.2 1.6" dir="-0.3 0.6 -0.7"/>'
            f'<geom type="cylinder" size="0.035 {waist_m / 2:.6g}" pos="0 0 {waist_m / 2:.6g}" '
            'rgba="0.35 0.35 0.4 1" contype="0" conaffinity="0"/>')


class RenderError(MidiDancerError):
    """The machine cannot render offscreen, or cannot write the format asked for."""


def _frames_at(times_s: np.ndarray, fps: float) -> np.ndarray:
    return np.arange(float(times_s[0]), float(times_s[-1]) + 1e-9, 1.0 / fps)


def check_render(out: str | Path):
    """Before the work: MuJoCo to draw the robot with (returned), and ffmpeg for an MP4."""
    mujoco = require_physics("drawing the robot (`rig render`, `retarget --preview`)")
    check_video(out)
    return mujoco


def render_motion(rig: Rig, times_s: np.ndarray, angles_rad: np.ndarray, out: str | Path,
                  size: tuple[int, int] = (320, 240), progress: Callable[[float], None] | None = None) -> int:
    """Render the rig moving through `angles_rad` (k, joints, rig joint order; radians) at `times_s` into
    `out` (.gif or .mp4), its duration the motion's; returns the number of frames written."""
    mujoco = check_render(out)
    out = Path(out)
    waist = rig.load.waist_to_shoulders_mm / 1000.0
    model = mujoco.MjModel.from_xml_string(rig_mjcf(rig).replace("<worldbody>", _scene(waist), 1))
    data = mujoco.MjData(model)
    width, height = size
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001 - no OpenGL context: one line, not a traceback
        raise RenderError(f"cannot render offscreen on this machine ({exc}); try MUJOCO_GL=egl or osmesa") from None
    camera = mujoco.MjvCamera()
    reach = max((a.reach_mm for a in rig.arms.values()), default=200.0) / 1000.0
    camera.lookat[:] = [0.0, 0.0, 1.6 * waist]
    camera.distance, camera.azimuth, camera.elevation = 2.2 * (waist + reach), 70.0, -10.0
    fps = 1000.0 / GIF_FRAME_MS if out.suffix == ".gif" else MP4_FPS
    frame_times = _frames_at(np.asarray(times_s), fps)
    poses = np.stack([np.interp(frame_times, times_s, angles_rad[:, i]) for i in range(len(rig.joints))], axis=1)
    columns = [int(model.joint(j.name).qposadr[0]) for j in rig.joints]
    with replacing(out, RenderError) as temporary:
        _write(mujoco, renderer, model, data, camera, columns, poses, temporary, fps, progress)
    return len(frame_times)


def _write(mujoco, renderer, model, data, camera, columns: list[int], poses: np.ndarray, out: Path,
           fps: float, progress) -> None:
    """Every frame (a row of `poses`: the joints' angles at the model's `columns`) into `out`: piped to
    ffmpeg (.mp4) or kept, 64 colours each, for one GIF."""
    images = []
    height, width = renderer.height, renderer.width
    sink = _ffmpeg(out, width, height, fps) if out.suffix == ".mp4" else None
    try:
        for n, pose in enumerate(poses):
            data.qpos[columns] = pose
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            image = renderer.render()
            if sink is not None:
                sink.stdin.write(image.tobytes())
            else:
                from PIL import Image

                images.append(Image.fromarray(image).convert("P", palette=Image.Palette.ADAPTIVE, colors=64))
            if progress is not None and n % 25 == 0:
                progress(n / len(poses))
    finally:
        renderer.close()
        if sink is not None:
            sink.stdin.close()
            sink.wait()
    if sink is None:
        images[0].save(out, save_all=True, append_images=images[1:], duration=GIF_FRAME_MS, loop=0)
    elif sink.returncode:
        raise RenderError(f"{out}: ffmpeg failed (exit {sink.returncode})")


def _ffmpeg(out: Path, width: int, height: int, fps: float) -> subprocess.Popen:
    return subprocess.Popen(["ffmpeg", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
                             "-s", f"{width}x{height}", "-r", f"{fps:g}", "-i", "-", "-pix_fmt", "yuv420p",
                             "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", str(out)], stdin=subprocess.PIPE)
