"""swarmgpt.export: hand the certified show to real drones and people.

``export_all`` writes any of :data:`FORMATS` into one folder::

    OUT/crazyswarm/     cfN_partK.csv, crazyflies.yaml, fly_show.py + show.json, README.md,
                        manifest.json
    OUT/show.skyc       Skybrush show (trajectories, lights, cues, the song)
    OUT/setpoints.csv   t,drone,x,y,z,vx,vy,vz,ax,ay,az,yaw at the control rate, take-off to touchdown
    OUT/lights.csv      t,drone,r,g,b cue table (from the take-off)
    OUT/show.mp4        3-D preview with the song; OUT/poster.png its poster frame

Every file (and the crazyswarm folder as a whole) is written under a temporary name and renamed
into place, so a failed export never leaves a partial file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Iterable

from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ExportError
from swarmgpt.lights import LightTrack, light_track
from swarmgpt.music.types import MusicAnalysis
from swarmgpt.safety.types import Trajectories

FORMATS = ("crazyswarm", "skyc", "setpoints", "lights", "video")


def export_all(out_dir: Path, trajectories: Trajectories, config: SwarmConfig,
               analysis: MusicAnalysis | None = None, lights: LightTrack | None = None,
               audio_path: Path | None = None, formats: Iterable[str] = FORMATS,
               title: str = "swarmgpt show", video_size: tuple[int, int] = (1280, 720),
               video_fps: float = 24.0,
               progress: Callable[[float, str], None] | None = None) -> dict[str, list[Path]]:
    """Write the requested formats into ``out_dir``.

    Args:
        out_dir: the output folder (created if missing).
        trajectories, config: the certified show and its swarm.
        analysis: beats/chords/sections: cues, the video's beat indicator, and the light track
            when ``lights`` is not given.
        lights: the LED track; made from ``analysis`` with the default style when omitted.
        audio_path: the song (embedded in the .skyc, muxed into the video).
        formats: any of :data:`FORMATS`.
        title: the show's title (video, .skyc).
        video_size, video_fps: the video's (width, height) in px (multiples of 16) and frame rate.
        progress: ``progress(fraction, message)``.

    Returns:
        the paths written, per format.

    Raises:
        ExportError: an unknown format, a format whose inputs are missing, or a crazyswarm or
            skyc export of a show that does not start and end on the ground (made before
            take-off and landing were part of a show).
    """
    from swarmgpt.export import crazyswarm, skyc, tables, video

    formats = list(dict.fromkeys(formats))
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ExportError(f"export: unknown format(s) {', '.join(map(repr, unknown))} "
                          f"(known: {', '.join(FORMATS)})")
    if lights is None and analysis is not None:
        lights = light_track(analysis, trajectories.n_drones)
    if "lights" in formats and lights is None:
        raise ExportError("export: the lights format needs a light track or a music analysis")
    out_dir = Path(out_dir)
    written: dict[str, list[Path]] = {}

    def report(done: int, message: str) -> None:
        if progress is not None:
            progress(done / len(formats), message)

    for i, name in enumerate(formats):
        report(i, f"exporting {name}")
        if name == "crazyswarm":
            result = crazyswarm.write(trajectories, config, out_dir / "crazyswarm")
            written[name] = sorted(result.folder.iterdir())
        elif name == "skyc":
            written[name] = [skyc.write(trajectories, config, out_dir / "show.skyc", analysis,
                                        lights, audio_path, title)]
        elif name == "setpoints":
            written[name] = [tables.write_setpoints(trajectories, out_dir / "setpoints.csv")]
        elif name == "lights":
            written[name] = [tables.write_light_cues(lights, out_dir / "lights.csv",
                                                     float(trajectories.t[0]))]
        else:
            info = video.write(trajectories, config, out_dir / "show.mp4", out_dir / "poster.png",
                               lights, analysis, audio_path, title, video_size, video_fps)
            written[name] = [info.path, info.poster]
    report(len(formats), f"exported {', '.join(formats)} to {out_dir}")
    return written


__all__ = ["FORMATS", "export_all"]
