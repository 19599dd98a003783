"""The song re-timed for a show file: delayed so that it starts on beat 0 when the file's clock
starts at the take-off (show time t[0] < 0), encoded by the ffmpeg that imageio-ffmpeg bundles."""

from __future__ import annotations

import subprocess
from pathlib import Path

import imageio_ffmpeg

from swarmgpt.errors import ExportError

#: ffmpeg output options per use: MPEG audio (what Skybrush reads), PCM for muxing.
MP3 = ("-codec:a", "libmp3lame", "-q:a", "3", "-f", "mp3")
WAV = ("-codec:a", "pcm_s16le", "-f", "wav")


def delayed_song(song: Path, out: Path, lead_s: float, encoding: tuple[str, ...],
                 duration_s: float | None = None, what: str = "export") -> Path:
    """Write ``song`` to ``out`` with ``lead_s`` seconds of silence in front of it.

    Args:
        song: any audio file ffmpeg reads.
        out: the file to write.
        lead_s: silence before the song, s (≤ 0: none).
        encoding: ffmpeg output options, e.g. :data:`MP3` or :data:`WAV`.
        duration_s: the output's exact length, s (padded with silence or cut); None: as long
            as the delayed song.
        what: the export's name, for the message.

    Raises:
        ExportError: ffmpeg cannot read or encode the song.
    """
    delay_ms = int(round(max(lead_s, 0.0) * 1000))
    filters = f"adelay=delays={delay_ms}:all=1" + (",apad" if duration_s is not None else "")
    command = [imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-loglevel", "error", "-y",
               "-i", str(song), "-vn", "-af", filters,
               *(("-t", f"{duration_s:.3f}") if duration_s is not None else ()), *encoding, str(out)]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise ExportError(f"{what}: ffmpeg could not encode {song}: {result.stderr.strip()[-400:]}")
    return Path(out)
