"""A 60-minute file is analysed in bounded memory (the audio is streamed in blocks)."""

from __future__ import annotations

import json
import subprocess
import sys

import mir_eval
import numpy as np
import pytest
import soundfile as sf

import songs

CHILD = r"""
import json, resource, sys, time
from swarmgpt import music
t = time.perf_counter()
a = music.analyze(sys.argv[1], cache=False)
print(json.dumps({"seconds": time.perf_counter() - t, "duration": a.duration,
                  "beats": a.beat_times.tolist(), "sections": len(a.sections),
                  "chords": sorted(set(a.beat_chords)), "bpb": a.beats_per_bar,
                  "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def long_file(path, minutes: float, sr: int = 16000):
    """``minutes`` of a 30 s loop (120 BPM clicks and triads), written block by block."""
    y, beats, _ = songs.synth(bpm=120, bars=15, sr=sr)
    loop = y[: sr * 30]
    with sf.SoundFile(path, "w", sr, 1, subtype="PCM_16") as f:
        for _ in range(int(minutes * 2)):
            f.write(loop)
    period = 0.5
    return np.arange(0, minutes * 60 - 0.25, period)


def analyse_in_child(path):
    r = subprocess.run([sys.executable, "-c", CHILD, str(path)], capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_an_hour_in_bounded_memory(tmp_path):
    short_truth = long_file(tmp_path / "short.wav", 3)
    short = analyse_in_child(tmp_path / "short.wav")
    truth = long_file(tmp_path / "hour.wav", 60)
    hour = analyse_in_child(tmp_path / "hour.wav")
    (tmp_path / "hour.wav").unlink()
    assert hour["duration"] == pytest.approx(3600.0)
    assert mir_eval.beat.f_measure(truth, np.array(hour["beats"])) >= 0.98
    assert mir_eval.beat.f_measure(short_truth, np.array(short["beats"])) >= 0.98
    assert hour["bpb"] == 4 and set(hour["chords"]) >= {"C:maj", "A:min", "F:maj", "G:maj"}
    # Measured alone: ~340 MB for 3 min, ~490 MB for 60 min (libraries and JIT code ~250 MB of
    # that); a full-resolution STFT of the hour alone would be 1.3 GB. The absolute figure is not
    # a measure of streaming: it rose to 1.5 GB for both files alike in one full parallel run
    # (numba compiling in the children), so the bound that proves streaming is the growth from
    # 3 to 60 min, well under what the hour's STFT would add.
    assert hour["maxrss_mb"] - short["maxrss_mb"] < 350
