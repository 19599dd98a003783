"""How lively a song is, and how much livelier its loud stretches are than its quiet ones.

The choreographer uses both where the person's words say nothing: the song's level (tempo,
absolute loudness, onset density) sets how fast the show flies on the whole, a fast loud song
livelier than a slow quiet one; each stretch's loudness *relative to the song's mean* sets how
much faster or slower than that it flies. The relative term is a ratio of RMS amplitudes
(:func:`loudness_pace`): a part 4.5 dB louder than another is about twice as fast, whatever the song's
quietest or loudest moment (a min-max scale put a verse 4.5 dB under its chorus at 0.8 of the
range behind a very quiet intro, and it flew as fast as the chorus). The same ratio, beat by
beat, sets the pace within an action (:func:`swarmgpt.motion.timeline.plan_actions`).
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
#: The song's level: tempo sets songs apart most; a song's own loudness contrast is not in it
#: (it sets the parts apart, see :func:`loudness_pace`) and counts as its middle, 0.5.
WEIGHTS = {"relative_loudness": 0.5, "loudness": 0.1, "onsets": 0.1, "tempo": 0.3}
#: Speed goes as the RMS amplitude relative to the song's mean to this power: a part 4.5 dB
#: louder flies 1.96x as fast (1.0 gave 1.68x, and the option grid's steps of up to 15 %
#: then blurred differences of a dB or two between stretches of a song).
PACE_EXPONENT = 1.3
#: The pace of a stretch stays within [1 / MAX_PACE, MAX_PACE] of the song's (a near-silent
#: break would otherwise stop the show, a lone hit spike it).
MAX_PACE = 4.0


def mean_dbfs(dbfs: np.ndarray) -> float:
    """The loudness of a run of beats: the mean power of their RMS levels, dBFS."""
    power = np.power(10.0, np.asarray(dbfs, dtype=float) / 10.0)
    return float(10.0 * np.log10(max(power.mean(), 1e-12)))


def _amplitude_pace(dbfs: np.ndarray, reference_dbfs: float) -> np.ndarray:
    """(A / A_ref) ** :data:`PACE_EXPONENT` of loudness ``dbfs`` (any shape) against
    ``reference_dbfs``, A the RMS amplitude."""
    return np.power(10.0, PACE_EXPONENT * (np.asarray(dbfs, dtype=float) - reference_dbfs) / 20.0)


def loudness_pace(dbfs: np.ndarray, reference_dbfs: float) -> np.ndarray:
    """How fast a stretch of loudness ``dbfs`` moves relative to one at ``reference_dbfs``:
    (A / A_ref) ** :data:`PACE_EXPONENT`, A the RMS amplitude, within
    [1 / :data:`MAX_PACE`, :data:`MAX_PACE`].

    Args:
        dbfs: any shape, dBFS.

    Returns:
        same shape, dimensionless, > 0.
    """
    return np.clip(_amplitude_pace(dbfs, reference_dbfs), 1.0 / MAX_PACE, MAX_PACE)


def beat_pace(beat_dbfs: np.ndarray) -> np.ndarray:
    """How fast the show moves at each beat: (A / A_mean) ** :data:`PACE_EXPONENT`, A the
    beat's RMS amplitude and A_mean the song's; not bounded (the timeline keeps the pace
    within an action to a range of its own).

    Args:
        beat_dbfs: shape (B,), dBFS.

    Returns:
        shape (B,), dimensionless, > 0.
    """
    beat_dbfs = np.asarray(beat_dbfs, dtype=float)
    if not beat_dbfs.size:
        return np.ones(0)
    return _amplitude_pace(beat_dbfs, mean_dbfs(beat_dbfs))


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


def span_dbfs(analysis: MusicAnalysis, spans: Sequence[tuple[int, int]]) -> np.ndarray:
    """The loudness of each span of beats [start, end] (:func:`mean_dbfs` of its beats), dBFS,
    shape (P,)."""
    return np.array([mean_dbfs(analysis.beat_dbfs[a:max(b, a + 1)]) for a, b in spans], dtype=float)


def song_energy(analysis: MusicAnalysis) -> float:
    """The motion energy of the song as a whole, in [0, 1] (0 calm, 1 as lively as it gets):
    tempo, absolute loudness and onset density; the song's own contrast counts as its middle.
    """
    dbfs = mean_dbfs(analysis.beat_dbfs) if analysis.beat_dbfs.size else QUIET_DBFS
    absolute = float(np.clip((dbfs - QUIET_DBFS) / (LOUD_DBFS - QUIET_DBFS), 0.0, 1.0))
    times = analysis.beat_times
    # Without a novelty curve (a synthetic analysis) the beat novelty stands in for onsets.
    if analysis.novelty.size and times.size >= 2:
        onsets = float(np.clip(onset_density(analysis.novelty, analysis.novelty_rate, float(times[0]),
                                             float(times[-1])) / BUSY_ONSETS_PER_S, 0.0, 1.0))
    else:
        onsets = float(np.clip(np.mean(analysis.beat_novelty), 0.0, 1.0)) if analysis.beat_novelty.size else 0.0
    tempo = float(np.clip((analysis.tempo_bpm - SLOW_BPM) / (FAST_BPM - SLOW_BPM), 0.0, 1.0))
    energy = (WEIGHTS["relative_loudness"] * 0.5 + WEIGHTS["loudness"] * absolute
              + WEIGHTS["onsets"] * onsets + WEIGHTS["tempo"] * tempo)
    return float(np.clip(energy, 0.0, 1.0))


def span_pace(analysis: MusicAnalysis, spans: Sequence[tuple[int, int]]) -> np.ndarray:
    """How fast each span of beats moves relative to the song as a whole: the
    :func:`loudness_pace` of its loudness against the song's mean, shape (P,)."""
    if not analysis.beat_dbfs.size:
        return np.ones(len(spans))
    return loudness_pace(span_dbfs(analysis, spans), mean_dbfs(analysis.beat_dbfs))
