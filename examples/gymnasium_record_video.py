"""
Gymnasium, with ``RecordVideo``
===============================

Each task is a Gymnasium environment (:doc:`/gymnasium`). Here an episode of ``pdip_mj/Balance-v0`` from a tilted
start, with the paper's LQR gain acting on the observation, recorded by Gymnasium's own ``RecordVideo`` wrapper.
``render_fps`` is 1/T_s, so the video plays the episode at its own length.
"""

import pathlib

import gymnasium
import matplotlib.pyplot as plt
import numpy as np
from gymnasium.wrappers import RecordVideo

from pdip_mj import controllers

env = gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0", render_mode="rgb_array",
                     task_kwargs={"initial_state": [0.04, -0.1, 0.04, -0.15, 0, 0, 0, 0], "time_limit": 4.0})
env = RecordVideo(env, "videos", name_prefix="balance", episode_trigger=lambda episode: True)
K = controllers.make("lqr").K  # u = −K x, in N; the environment takes [−1, 1] (±5 N)
observation, info = env.reset(seed=0)
frames, total, done = [env.render()], 0.0, False
while not done:
    action = np.clip(-K @ observation / 5.0, -1, 1).astype(np.float32)
    observation, reward, terminated, truncated, info = env.step(action)
    total += reward
    done = terminated or truncated
    if len(frames) < 3 and info["time"] >= len(frames) * 1.0:
        frames.append(env.render())
env.close()
print(f"return {total:.1f} over {info['time']:.2f} s; fell: {info['fallen']}")
print("recorded:", *sorted(p.name for p in pathlib.Path("videos").glob("*.mp4")))

# %%
# Frames at 0, 1 and 2 s, as ``env.render()`` returns them:
fig, axes = plt.subplots(1, 3, figsize=(12, 3), layout="constrained")
for ax, frame, second in zip(axes, frames, (0, 1, 2)):
    ax.imshow(frame)
    ax.set_title(f"t = {second} s")
    ax.axis("off")
