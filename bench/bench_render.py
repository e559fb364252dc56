"""Speed of headless video (floor: >= 40 frames/s end to end at 640x480 with the default settings).

Run: ``.venv/bin/python bench/bench_render.py``.  End to end = replay, render, overlay and H.264 encode of a
10 s run (300 frames at 30 fps) by `pdip_mj.render.write_video`.  Beside it, measured in the same run on
this shared machine: the bare `mujoco.Renderer` loop with the same settings (no overlay, no encoding),
and with MuJoCo's own defaults (shadows, 4x MSAA) for scale.
"""

import statistics
import tempfile
import time

import mujoco
from bench_json import write

import pdip_mj
from pdip_mj import controllers, paper, render

FRAMES = 300


def bare_render_fps(offsamples: int, shadows: bool, frames: int, all_lights: bool = False) -> float:
    """Render-only frames per second; shadows from the key light (as the videos), or from every light."""
    model = pdip_mj.build_model()
    model.vis.quality.offsamples = offsamples
    model.light_castshadow[:] = shadows if all_lights else False
    model.light_castshadow[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "key")] = shadows
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, 480, 640)
    start = time.perf_counter()
    for i in range(frames):
        data.qpos[0] = 0.001 * i
        mujoco.mj_fwdPosition(model, data)
        renderer.update_scene(data, camera="track")  # a model camera, same scene size as the default's
        renderer.render()
    renderer.close()
    return frames / (time.perf_counter() - start)


def end_to_end_fps(trajectory, quality: str, repeats: int = 3) -> float:
    walls = []
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(repeats):
            start = time.perf_counter()
            render.write_video(trajectory, f"{folder}/run.mp4", quality=quality, progress=False)
            walls.append(time.perf_counter() - start)
    return FRAMES / statistics.median(walls)


def main():
    trajectory = pdip_mj.simulate(controllers.make("ofmpc"), paper.X_BARBAR, FRAMES / render.DEFAULT_FPS)
    defaults = bare_render_fps(offsamples=4, shadows=True, frames=30, all_lights=True)
    print(f"reference: MuJoCo's defaults (shadows, 4x MSAA), render only: {defaults:6.1f} frames/s")
    print(f"{'quality':8s} {'render only':>12s} {'end to end':>11s} {'10 s video in':>14s} {'/ defaults':>11s}")
    rows = []
    for quality, settings in render.QUALITY.items():
        bare = bare_render_fps(settings.offsamples, shadows=settings.shadows, frames=FRAMES)
        fps = end_to_end_fps(trajectory, quality)
        print(f"{quality:8s} {bare:9.1f} f/s {fps:7.1f} f/s {FRAMES / fps:12.2f} s {fps / defaults:10.1f}x")
        shown = (f"{settings.offsamples}× MSAA" if settings.offsamples else "no MSAA",
                 "the key light's shadows" if settings.shadows else "no shadows",
                 f"x264 {settings.preset}, CRF {settings.crf}")
        rows.append([quality, ", ".join(shown), f"{bare:.0f} f/s", f"{fps:.0f} f/s", f"{FRAMES / fps:.1f} s"])
    rows.append(["MuJoCo's defaults, for scale", "shadows from every light, 4× MSAA", f"{defaults:.0f} f/s", "", ""])
    write("render", "bench/bench_render.py", {"quality": {
        "headers": ["--quality", "settings", "render only", "end to end",
                    f"{FRAMES / render.DEFAULT_FPS:g} s video in"],
        "rows": rows}})


if __name__ == "__main__":
    main()
