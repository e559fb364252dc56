"""Every committed video, poster and map is what its command in the Makefile makes: the file's own metadata
(the runs, poster times and video settings a poster holds; the sweep a map holds; the MP4's size, rate and
length) matches the command, and the command runs (briefly)."""

import json
import pathlib
import re
import shlex

import imageio_ffmpeg
import pytest
from PIL import Image

from pdip_mj import render
from pdip_mj.cli import build_parser, main, runs_of, sweep_of

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _commands() -> list[list[str]]:
    """The pdip-mj and cp command lines of the Makefile's demo and artefacts recipes, continuations joined."""
    text = (ROOT / "Makefile").read_text().replace("\\\n", " ")
    commands, target = [], None
    for line in text.splitlines():
        if re.match(r"^[a-z-]+:", line):
            target = line.split(":")[0]
        elif line.startswith("\t") and target in ("demo", "artefacts"):
            words = shlex.split(line.strip())
            if words[0].endswith("pdip-mj") and words[1] != "check-model":
                commands.append(words[1:])
            elif words[0] == "cp":
                commands.append(words)
    return commands


COMMANDS = _commands()
VIDEOS = [c for c in COMMANDS if "--video" in c]
#: Each ``cp`` of a command's output into the repository, with the command that made it.
COPIES = [(next(c for c in reversed(COMMANDS[:i]) if c[0] != "cp"), cp) for i, cp in enumerate(COMMANDS)
          if cp[0] == "cp"]
SWEEPS = [(c, cp) for c, cp in COPIES if c[0] == "sweep"]
PLOTS = [(c, cp) for c, cp in COPIES if c[0] != "sweep"]


def test_every_committed_artefact_has_its_command():
    made = {c[c.index("--video") + 1] for c in VIDEOS} | {cp[2] for _, cp in COPIES}
    made |= {v.replace(".mp4", ".png") for v in made if v.endswith(".mp4")}
    committed = {str(p.relative_to(ROOT)) for folder in ("videos", "docs") for p in (ROOT / folder).rglob("*.*")
                 if p.suffix != ".md"}  # the pages are written, not made
    assert committed == made


@pytest.mark.parametrize("command", VIDEOS, ids=[c[c.index("--video") + 1] for c in VIDEOS])
def test_a_video_and_its_poster_are_what_the_command_makes(command, tmp_path):
    args = build_parser().parse_args(command)
    runs, _ = runs_of(args)
    video = ROOT / args.video
    meta = json.loads(Image.open(video.with_suffix(".png")).text[render.POSTER_KEY])
    assert meta["runs"] == [run.to_dict() for run in runs]
    assert meta["poster_s"] == args.poster
    assert (meta["fps"], meta["size"], meta["camera"], meta["quality"]) == (args.fps, list(args.size), args.camera,
                                                                           args.quality)
    info = next(imageio_ffmpeg.read_frames(str(video)))
    assert tuple(info["size"]) == (args.size[0] * len(runs), args.size[1]) and info["fps"] == pytest.approx(args.fps)
    assert info["duration"] == pytest.approx(max(meta["durations_s"]), abs=2 / args.fps)
    width, height = Image.open(video.with_suffix(".png")).size
    assert (width, height) == (args.size[0] * len(runs), args.size[1] * len(args.poster))
    short = list(command)
    short[short.index("--video") + 1] = str(tmp_path / "v.mp4")
    short[short.index("--poster") + 1] = "0.1"
    short[short.index("--out") + 1] = str(tmp_path / "out")
    assert main([*short, "--duration", "0.5", "--size", "160x120", "--quiet"]) == 0
    assert (tmp_path / "v.mp4").stat().st_size > 0


@pytest.mark.parametrize("command, copy", SWEEPS, ids=[cp[2] for _, cp in SWEEPS])
def test_a_map_is_the_sweep_its_command_describes(command, copy):
    args = build_parser().parse_args(command)
    assert copy[1] == f"{args.out}/roa.png"
    assert json.loads(Image.open(ROOT / copy[2]).text[render.POSTER_KEY]) == sweep_of(args).spec()


@pytest.mark.parametrize("command, copy", PLOTS, ids=[cp[2] for _, cp in PLOTS])
def test_a_plot_is_of_the_runs_its_command_describes(command, copy):
    args = build_parser().parse_args(command)
    assert copy[1].startswith(f"{args.out}/") and "--plot" in command
    runs, _ = runs_of(args)
    meta = json.loads(Image.open(ROOT / copy[2]).text[render.POSTER_KEY])
    assert meta["runs"] == [run.to_dict() for run in runs]
