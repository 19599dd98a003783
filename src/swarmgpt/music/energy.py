"""How lively each stretch of a song is: loudness, onset density, novelty and tempo folded into
one motion-energy level in [0, 1] per span of beats.

The choreographer uses it as the default energy of a part where the person's words say
nothing: quiet parts calm, loud parts lively, a fast loud song livelier than a slow quiet one.
Loudness counts twice: relative to the rest of the song (so a song's own contrast shows) and
absolute (so songs differ from each other).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from swarmgpt.music.types import MusicAnalysis

#: dBFS mapped to 0 and 1 of the absolute loudness term.
QUIET_DBFS, LOUD_DBFS = -32.0, -10.0
#: Tempi mapped to 0 and 1 of the tempo term, BPM.
SLOW_BPM, FAST_BPM = 60.0, 140.0
#: Onsets per second mapped to 1 of the onset-density term.
BUSY_ONSETS_PER_S = 4.0
#: Below this loudness range (dB) a song has no contrast of its own: the relative term is 0.5.
FLAT_RANGE_DB = 3.0
#: The song's own loudness contrast leads (a busy but quieter verse must not outrun a loud
#: chorus: the demo's verse has twice the chorus's onsets); tempo sets songs apart.
WEIGHTS = {"relative_loudness": 0.5, "loudness": 0.1, "onsets": 0.1, "tempo": 0.3}


def mean_dbfs(dbfs: np.ndarray) -> float:
    """The loudness of a run of beats: the mean power of their RMS levels, dBFS."""
    power = np.power(10.0, np.asarray(dbfs, dtype=float) / 10.0)
    return float(10.0 * np.log10(max(power.mean(), 1e-12)))


def onset_density(novelty: np.ndarray, rate: float, start: float, end: float,
                  threshold: float = 0.2) -> float:
    """Peaks of the novelty curve above ``threshold`` per second in [start, end] s.

    Args:
        novelty: shape (F,), in [0, 1], sampled at ``rate`` Hz.
    """
    if novelty.size < 3 or end <= start:
        return 0.0
    a, b = int(start * rate), min(int(end * rate) + 1, novelty.size)
    run = novelty[a:b]
    if run.size < 3:
        return 0.0
    peaks = (run[1:-1] > run[:-2]) & (run[1:-1] >= run[2:]) & (run[1:-1] > threshold)
    return float(peaks.sum() / (end - start))


def span_features(analysis: MusicAnalysis, spans: Sequence[tuple[int, int]]) -> dict[str, np.ndarray]:
    """Per span of beats [start, end]: loudness (dBFS), mean beat novelty, onsets per second.

    Returns:
        {"dbfs": (P,), "novelty": (P,), "onsets": (P,)}.
    """
    times = analysis.beat_times
    dbfs, novelty, onsets = [], [], []
    for start, end in spans:
        beats = slice(start, max(end, start + 1))
        dbfs.append(mean_dbfs(analysis.beat_dbfs[beats]))
        novelty.append(float(np.mean(analysis.beat_novelty[beats])))
        onsets.append(onset_density(analysis.novelty, analysis.novelty_rate, float(times[start]), float(times[end])))
    return {"dbfs": np.array(dbfs), "novelty": np.array(novelty), "onsets": np.array(onsets)}


def span_energy(analysis: MusicAnalysis, spans: Sequence[tuple[int, int]]) -> np.ndarray:
    """The motion energy of each span of beats, in [0, 1] (0 calm, 1 as lively as it gets).

    Args:
        spans: (start beat, end beat) per span.

    Returns:
        shape (P,).
    """
    features = span_features(analysis, spans)
    dbfs = features["dbfs"]
    loud_range = float(np.ptp(dbfs)) if dbfs.size else 0.0
    relative = (dbfs - dbfs.min()) / loud_range if loud_range >= FLAT_RANGE_DB else np.full_like(dbfs, 0.5)
    absolute = np.clip((dbfs - QUIET_DBFS) / (LOUD_DBFS - QUIET_DBFS), 0.0, 1.0)
    # Without a novelty curve (a synthetic analysis) the beat novelty stands in for onsets.
    onsets = (np.clip(features["onsets"] / BUSY_ONSETS_PER_S, 0.0, 1.0) if analysis.novelty.size
              else np.clip(features["novelty"], 0.0, 1.0))
    tempo = float(np.clip((analysis.tempo_bpm - SLOW_BPM) / (FAST_BPM - SLOW_BPM), 0.0, 1.0))
    energy = (WEIGHTS["relative_loudness"] * relative + WEIGHTS["loudness"] * absolute
              + WEIGHTS["onsets"] * onsets + WEIGHTS["tempo"] * tempo)
    return np.clip(energy, 0.0, 1.0)
