"""Test songs with known answers: MIDI written here, rendered offline through fluidsynth.

Each song is composed in *beats* on a tempo map, so the true beat times, downbeats and chord
intervals are exact. :func:`render` turns a :class:`Arrangement` into a WAV file with Debian's
``fluidsynth`` and ``/usr/share/sounds/sf2/FluidR3_GM.sf2`` (package ``fluid-soundfont-gm``),
cached by the MIDI's content under ``swarmgpt.CACHE_DIR / "test-songs"``
(``~/.cache/swarmgpt/test-songs`` by default).

    >>> song = get_song("band_110")        # a Song: .path, .beats, .chord_intervals, ...
    >>> [s.name for s in song_set()]       # the scored set

``score_beats`` / ``score_chords`` are the mir_eval measures the tests and the bench report:
beat F-measure with a 70 ms window (no trimming of early beats: a silent intro counts), and
the ``majmin`` duration-weighted chord overlap.

The toolkit (``Arrangement`` and the part writers) is also used by ``scripts/make_demo_song.py``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

SOUNDFONT = Path("/usr/share/sounds/sf2/FluidR3_GM.sf2")
RENDER_RATE = 44100

PITCH_CLASS = {"C": 0, "C#": 1, "Db": 1, "D": 2, "D#": 3, "Eb": 3, "E": 4, "F": 5, "F#": 6,
               "Gb": 6, "G": 7, "G#": 8, "Ab": 8, "A": 9, "A#": 10, "Bb": 10, "B": 11}

# General MIDI programs (0-based) used below.
GM = {"piano": 0, "epiano": 4, "organ": 16, "nylon": 24, "steel": 25, "bass": 33, "fretless": 35,
      "synthbass": 38, "strings": 48, "slowstrings": 49, "pizzicato": 45, "brass": 61,
      "flute": 73, "lead": 80, "pad": 89, "timpani": 47, "choir": 52, "vibes": 11}

KICK, SNARE, RIM, CLAP, HAT, OPEN_HAT, CRASH, RIDE, TOM_LO, TOM_HI, SHAKER = (
    36, 38, 37, 39, 42, 46, 49, 51, 45, 50, 70)


def chord_pitches(label: str) -> list[int]:
    """Pitch classes of a mir_eval triad label (``C:maj``, ``F#:min``)."""
    root, quality = label.split(":")
    pc = PITCH_CLASS[root]
    third = 4 if quality == "maj" else 3
    return [pc, (pc + third) % 12, (pc + 7) % 12]


def voice(label: str, low: int = 55) -> list[int]:
    """A close triad voicing of ``label`` with every note at or above MIDI ``low``."""
    out = []
    for pc in chord_pitches(label):
        n = low + (pc - low) % 12
        out.append(n)
    return sorted(out)


def bass_note(label: str, low: int = 36) -> int:
    return low + (chord_pitches(label)[0] - low) % 12


# ------------------------------------------------------------------------------------------
# Composition in beats on a tempo map
# ------------------------------------------------------------------------------------------

@dataclasses.dataclass
class Arrangement:
    """Notes placed in beats; ``tempo(b)`` gives the tempo (BPM) of beat ``b``.

    Args:
        name: the song's name (also its cache key's prefix).
        n_beats: length in beats (the last beat index is ``n_beats - 1``).
        tempo: BPM, a number or a function of the beat index.
        beats_per_bar: the meter's beats per bar.
        lead_in: seconds of silence before beat 0.
        pickup: beats before the first downbeat (an anacrusis): bar ``k`` starts on beat
            ``pickup + k * beats_per_bar``.
    """

    name: str
    n_beats: int
    tempo: float | object = 120.0
    beats_per_bar: int = 4
    lead_in: float = 0.0
    pickup: int = 0

    def __post_init__(self):
        self.notes: dict[tuple[int, bool], list[tuple[int, float, float, int]]] = {}
        self.chords: list[tuple[float, float, str]] = []  # (start_beat, end_beat, label)
        self.sections: list[tuple[float, str]] = []  # (start_beat, letter)
        bpm = [float(self.tempo(b)) if callable(self.tempo) else float(self.tempo)
               for b in range(self.n_beats + 8)]
        self._beat_s = self.lead_in + np.concatenate([[0.0], np.cumsum(60.0 / np.array(bpm))])

    def time(self, beat: float) -> float:
        """Seconds at a (fractional) beat position."""
        i = int(np.floor(beat))
        frac = beat - i
        return float(self._beat_s[i] + frac * (self._beat_s[i + 1] - self._beat_s[i]))

    def note(self, program: int | str, pitch: int, start: float, dur: float, vel: int = 90,
             drum: bool = False) -> None:
        """One note from beat ``start`` lasting ``dur`` beats."""
        prog = GM[program] if isinstance(program, str) else program
        self.notes.setdefault((prog, drum), []).append((int(pitch), start, start + dur, int(vel)))

    def drum(self, pitch: int, start: float, vel: int = 100) -> None:
        self.note(0, pitch, start, 0.25, vel, drum=True)

    def chord(self, label: str, start: float, end: float) -> None:
        """Declare the sounding chord over ``[start, end)`` beats (the ground truth)."""
        self.chords.append((start, end, label))

    def section(self, start: float, letter: str) -> None:
        self.sections.append((start, letter))

    # -- ground truth ------------------------------------------------------------------------
    def bar(self, k: float) -> float:
        """The beat on which bar ``k`` starts."""
        return self.pickup + k * self.beats_per_bar

    def beat_times(self) -> np.ndarray:
        return self._beat_s[: self.n_beats].copy()

    def downbeat_times(self) -> np.ndarray:
        return self._beat_s[self.pickup: self.n_beats: self.beats_per_bar].copy()

    def chord_truth(self) -> tuple[np.ndarray, list[str]]:
        """Intervals (s, shape (n, 2)) and labels from 0 s to the last chord's end, ``N`` in
        the gaps (the silent lead-in)."""
        intervals, labels, t = [], [], 0.0
        for start, end, label in sorted(self.chords):
            s, e = self.time(start), self.time(end)
            if s > t + 1e-9:
                intervals.append((t, s))
                labels.append("N")
            intervals.append((s, e))
            labels.append(label)
            t = e
        return np.array(intervals), labels

    # -- MIDI --------------------------------------------------------------------------------
    def to_midi(self):
        import pretty_midi

        pm = pretty_midi.PrettyMIDI(initial_tempo=120.0)
        for (prog, drum), notes in sorted(self.notes.items()):
            inst = pretty_midi.Instrument(program=prog, is_drum=drum)
            for pitch, s, e, vel in notes:
                inst.notes.append(pretty_midi.Note(velocity=vel, pitch=pitch,
                                                   start=self.time(s), end=self.time(e)))
            pm.instruments.append(inst)
        return pm


# ------------------------------------------------------------------------------------------
# Part writers: each fills a range of bars with one instrument's pattern
# ------------------------------------------------------------------------------------------

def lay_chords(arr: Arrangement, progression: list[str], bar0: int, n_bars: int,
               per_bar: int = 1) -> list[str]:
    """Declare the chords (``per_bar`` per bar, cycling ``progression``) for bars
    ``bar0 .. bar0+n_bars-1``; returns the label per chord slot."""
    slot = arr.beats_per_bar / per_bar
    out = []
    for k in range(n_bars * per_bar):
        label = progression[k % len(progression)]
        start = arr.bar(bar0) + k * slot
        arr.chord(label, start, start + slot)
        out.append(label)
    return out


def slots(arr: Arrangement, labels: list[str], bar0: int, per_bar: int = 1):
    """(start_beat, length_beats, label) for each chord slot."""
    slot = arr.beats_per_bar / per_bar
    for k, label in enumerate(labels):
        yield arr.bar(bar0) + k * slot, slot, label


def block_chords(arr, prog, labels, bar0, per_bar=1, low=55, vel=72, pattern=None):
    """Chords struck on the beats of ``pattern`` (offsets in beats within a slot)."""
    for start, length, label in slots(arr, labels, bar0, per_bar):
        offs = pattern if pattern is not None else [i for i in range(int(length))]
        for j, o in enumerate(offs):
            nxt = offs[j + 1] if j + 1 < len(offs) else length
            for p in voice(label, low):
                arr.note(prog, p, start + o, max(0.2, nxt - o - 0.05), vel)


def pad_chords(arr, prog, labels, bar0, per_bar=1, low=55, vel=60):
    for start, length, label in slots(arr, labels, bar0, per_bar):
        for p in voice(label, low):
            arr.note(prog, p, start, length - 0.02, vel)


def arpeggio(arr, prog, labels, bar0, per_bar=1, low=60, vel=70, step=0.5):
    for start, length, label in slots(arr, labels, bar0, per_bar):
        ps = voice(label, low)
        ps = ps + [ps[0] + 12]
        n = int(round(length / step))
        for i in range(n):
            arr.note(prog, ps[i % len(ps)], start + i * step, step * 1.5, vel - 8 * (i % 2))


def bass_line(arr, prog, labels, bar0, per_bar=1, pattern=(0.0,), dur=0.9, vel=95, low=33,
              fifth_on=()):
    for start, length, label in slots(arr, labels, bar0, per_bar):
        root = bass_note(label, low)
        for i, o in enumerate(pattern):
            if o >= length:
                continue
            p = root + 7 if i in fifth_on else root
            arr.note(prog, p, start + o, dur, vel)


def melody(arr, prog, labels, bar0, per_bar=1, rhythm=(0, 1, 2, 3), vel=85, seed=0, low=67):
    """Chord tones of each slot on ``rhythm`` (beat offsets), a simple contour."""
    rng = np.random.default_rng(seed)
    for start, length, label in slots(arr, labels, bar0, per_bar):
        ps = voice(label, low) + [voice(label, low)[0] + 12]
        offs = [o for o in rhythm if o < length]
        for j, o in enumerate(offs):
            nxt = offs[j + 1] if j + 1 < len(offs) else length
            arr.note(prog, int(rng.choice(ps)), start + o, max(0.2, nxt - o - 0.1), vel)


def rock_drums(arr, bar0, n_bars, hats=0.5, kick=(0, 2), snare=(1, 3), vel=100, crash=True):
    bpb = arr.beats_per_bar
    for bar in range(bar0, bar0 + n_bars):
        b = arr.bar(bar)
        for k in kick:
            arr.drum(KICK, b + k, vel)
        for s in snare:
            arr.drum(SNARE, b + s, vel - 5)
        if hats:
            for i in range(int(bpb / hats)):
                arr.drum(HAT, b + i * hats, 70 if i % 2 else 85)
    if crash:
        arr.drum(CRASH, arr.bar(bar0), 90)


def pickup(arr: Arrangement, label: str, drums: bool = True, prog: str = "piano") -> None:
    """Fill the pickup beats: ``label`` on the beats (declared), a snare fill."""
    if arr.pickup == 0:
        return
    arr.chord(label, 0, arr.pickup)
    for b in range(arr.pickup):
        for p in voice(label, 60):
            arr.note(prog, p, b, 0.8, 60)
        arr.note(prog, bass_note(label, 36), b, 0.8, 70)
        if drums:
            arr.drum(SNARE, b, 70)
            arr.drum(SNARE, b + 0.5, 60)


# ------------------------------------------------------------------------------------------
# The song set
# ------------------------------------------------------------------------------------------

def piano_90() -> Arrangement:
    """Solo piano ballad, 90 BPM 4/4: bass octaves on 1 and 3, chords on every beat."""
    arr = Arrangement("piano_90", n_beats=48, tempo=90)
    prog = ["C:maj", "G:maj", "A:min", "F:maj"]
    labels = lay_chords(arr, prog, 0, 12)
    block_chords(arr, "piano", labels, 0, low=60, vel=70)
    bass_line(arr, "piano", labels, 0, pattern=(0, 2), dur=1.8, vel=85, low=36)
    melody(arr, "piano", labels, 0, rhythm=(0, 1.5, 2, 3), vel=80, seed=1, low=72)
    return arr


def band_110() -> Arrangement:
    """Pop band in A, 110 BPM 4/4 with a one-beat pickup: drums, bass eighths, organ + piano
    chords, a melody."""
    arr = Arrangement("band_110", n_beats=57, tempo=110, pickup=1)
    prog = ["A:maj", "E:maj", "F#:min", "D:maj"]
    pickup(arr, "E:maj")
    labels = lay_chords(arr, prog, 0, 14)
    rock_drums(arr, 0, 14)
    bass_line(arr, "bass", labels, 0, pattern=(0, 0.5, 1, 1.5, 2, 2.5, 3, 3.5), dur=0.4, low=33)
    pad_chords(arr, "organ", labels, 0, low=57, vel=55)
    block_chords(arr, "piano", labels, 0, low=60, vel=65, pattern=[0, 1, 2, 3])
    melody(arr, "flute", labels, 0, rhythm=(0, 1, 2, 2.5, 3), vel=80, seed=2, low=72)
    return arr


def dance_128() -> Arrangement:
    """Four-on-the-floor, 128 BPM, minor: kick every beat, off-beat hats and bass, pad."""
    arr = Arrangement("dance_128", n_beats=64, tempo=128)
    prog = ["A:min", "F:maj", "C:maj", "G:maj"]
    labels = lay_chords(arr, prog, 0, 16)
    for bar in range(16):
        b = bar * 4
        for i in range(4):
            arr.drum(KICK, b + i, 110)
            arr.drum(OPEN_HAT, b + i + 0.5, 70)
        arr.drum(CLAP, b + 1, 90)
        arr.drum(CLAP, b + 3, 90)
    bass_line(arr, "synthbass", labels, 0, pattern=(0.5, 1.5, 2.5, 3.5), dur=0.4, low=33)
    pad_chords(arr, "pad", labels, 0, low=57, vel=70)
    block_chords(arr, "epiano", labels, 0, low=64, vel=60, pattern=[0, 1.5, 3])
    return arr


def waltz_108() -> Arrangement:
    """A 3/4 waltz at 108 BPM after a two-beat pickup: piano bass on 1, chords on 2 and 3,
    strings sustained."""
    arr = Arrangement("waltz_108", n_beats=62, tempo=108, beats_per_bar=3, pickup=2)
    prog = ["F:maj", "C:maj", "D:min", "A#:maj"]
    pickup(arr, "C:maj", drums=False)
    labels = lay_chords(arr, prog, 0, 20)
    for start, length, label in slots(arr, labels, 0):
        arr.note("piano", bass_note(label, 36), start, 0.9, 95)
        for o in (1, 2):
            for p in voice(label, 60):
                arr.note("piano", p, start + o, 0.6, 68)
    pad_chords(arr, "strings", labels, 0, low=64, vel=50)
    melody(arr, "flute", labels, 0, rhythm=(0, 1, 2), vel=70, seed=3, low=72)
    return arr


def funk_100() -> Arrangement:
    """Syncopated funk, 100 BPM: kick on 1 and 2-and, chord stabs off the beat, 16th hats."""
    arr = Arrangement("funk_100", n_beats=48, tempo=100)
    prog = ["D:min", "G:maj", "E:min", "A:maj"]
    labels = lay_chords(arr, prog, 0, 12)
    for bar in range(12):
        b = bar * 4
        for k in (0, 1.5, 2.75):
            arr.drum(KICK, b + k, 105)
        for s in (1, 3):
            arr.drum(SNARE, b + s, 100)
        arr.drum(SNARE, b + 3.75, 50)
        for i in range(16):
            arr.drum(HAT, b + i * 0.25, 80 if i % 4 == 0 else 55)
    bass_line(arr, "bass", labels, 0, pattern=(0, 0.75, 1.5, 2.5, 3.25), dur=0.3, low=33,
              fifth_on=(2,))
    block_chords(arr, "epiano", labels, 0, low=60, vel=75, pattern=[0.5, 1.75, 2.5, 3.5])
    return arr


def tempo_change() -> Arrangement:
    """A band that speeds up from 96 to 124 BPM over bars 8-9, in E minor."""
    def bpm(b):
        return float(np.interp(b, [32, 40], [96, 124]))
    arr = Arrangement("tempo_change", n_beats=72, tempo=bpm)
    prog = ["E:min", "C:maj", "G:maj", "D:maj"]
    labels = lay_chords(arr, prog, 0, 18)
    rock_drums(arr, 0, 18)
    bass_line(arr, "bass", labels, 0, pattern=(0, 1, 2, 3), dur=0.8, low=28)
    block_chords(arr, "steel", labels, 0, low=55, vel=70, pattern=[0, 1, 2, 3])
    pad_chords(arr, "strings", labels, 0, low=64, vel=45)
    return arr


def silent_intro() -> Arrangement:
    """Four seconds of silence, then a band at 116 BPM (the intro must be ``N``, no beats)."""
    arr = Arrangement("silent_intro", n_beats=48, tempo=116, lead_in=4.0)
    prog = ["B:min", "G:maj", "D:maj", "A:maj"]
    labels = lay_chords(arr, prog, 0, 12)
    rock_drums(arr, 0, 12, kick=(0, 2.5), snare=(1, 3))
    bass_line(arr, "bass", labels, 0, pattern=(0, 1, 2, 2.5, 3), dur=0.45, low=35)
    block_chords(arr, "piano", labels, 0, low=59, vel=72, pattern=[0, 1, 2, 3])
    return arr


def strings_84() -> Arrangement:
    """A string ensemble at 84 BPM: pizzicato bass on each beat, staccato chords, pads."""
    arr = Arrangement("strings_84", n_beats=40, tempo=84)
    prog = ["D:min", "A#:maj", "F:maj", "C:maj", "G:min", "D:min", "A:maj", "D:min"]
    labels = lay_chords(arr, prog, 0, 10)
    bass_line(arr, "pizzicato", labels, 0, pattern=(0, 1, 2, 3), dur=0.5, vel=105, low=36)
    block_chords(arr, "pizzicato", labels, 0, low=57, vel=80, pattern=[0, 1, 2, 3])
    pad_chords(arr, "strings", labels, 0, low=62, vel=55)
    arr.note("timpani", bass_note(labels[0], 36), 0, 1, 100)
    return arr


def melodic_120() -> Arrangement:
    """A loud lead over inverted chords and a walking bass (passing tones), 120 BPM, in E-flat,
    after a two-beat pickup."""
    arr = Arrangement("melodic_120", n_beats=58, tempo=120, pickup=2)
    prog = ["D#:maj", "C:min", "G#:maj", "A#:maj", "G:min", "C:min", "F:min", "A#:maj"]
    pickup(arr, "A#:maj")
    labels = lay_chords(arr, prog, 0, 14)
    rock_drums(arr, 0, 14, hats=0.5)
    rng = np.random.default_rng(7)
    for k, (start, length, label) in enumerate(slots(arr, labels, 0)):
        root = bass_note(label, 33)
        third = root + (chord_pitches(label)[1] - chord_pitches(label)[0]) % 12
        nxt = bass_note(labels[(k + 1) % len(labels)], 33)
        # root, third, fifth, fifth, then a chromatic approach (passing tone) to the next root
        for o, p, d in ((0, root, 0.9), (1, third, 0.9), (2, root + 7, 0.9), (3, root + 7, 0.45),
                        (3.5, nxt - 1, 0.4)):
            arr.note("fretless", p, start + o, d, 95)
        inv = voice(label, 60)
        inv = inv[1:] + [inv[0] + 12]  # first inversion
        for o in (0, 1.5, 2, 3):
            for p in inv:
                arr.note("epiano", p, start + o, 0.45, 62)
        # melody: chord tones on strong beats, neighbours (non-chord tones) on the off-beats
        for o in range(4):
            ct = int(rng.choice(voice(label, 72)))
            arr.note("lead", ct, start + o, 0.45, 88)
            arr.note("lead", ct + int(rng.choice([-2, -1, 1, 2])), start + o + 0.5, 0.4, 80)
    return arr


def ballad_72() -> Arrangement:
    """A slow ballad at 72 BPM: piano arpeggios in eighths, brushes on 2 and 4, strings."""
    arr = Arrangement("ballad_72", n_beats=36, tempo=72)
    prog = ["G:maj", "E:min", "C:maj", "D:maj", "B:min", "E:min", "A:min", "D:maj", "G:maj"]
    labels = lay_chords(arr, prog, 0, 9)
    arpeggio(arr, "piano", labels, 0, low=55, vel=72, step=0.5)
    bass_line(arr, "piano", labels, 0, pattern=(0, 2), dur=1.9, vel=80, low=31)
    pad_chords(arr, "slowstrings", labels, 0, low=64, vel=50)
    for bar in range(9):
        arr.drum(SNARE, bar * 4 + 1, 45)
        arr.drum(SNARE, bar * 4 + 3, 45)
        arr.drum(KICK, bar * 4, 60)
    return arr


def sections_126() -> Arrangement:
    """A song with a form, 126 BPM: intro (A, 4 bars), verse (B, 8), chorus (C, 8), verse
    (B, 4), chorus (C, 8); the chorus is louder and fuller, with its own progression."""
    arr = Arrangement("sections_126", n_beats=32 * 4, tempo=126)
    verse, chorus = ["G:maj", "D:maj", "E:min", "C:maj"], ["C:maj", "D:maj", "B:min", "E:min"]
    bar = 0
    for letter, bars in (("A", 4), ("B", 8), ("C", 8), ("B", 4), ("C", 8)):
        arr.section(arr.bar(bar), letter)
        if letter == "A":
            labels = lay_chords(arr, verse, bar, bars)
            arpeggio(arr, "nylon", labels, bar, low=55, vel=70, step=0.5)
        elif letter == "B":
            labels = lay_chords(arr, verse, bar, bars)
            block_chords(arr, "nylon", labels, bar, low=55, vel=72, pattern=[0, 1, 2, 3])
            bass_line(arr, "bass", labels, bar, pattern=(0, 2, 2.5), dur=0.9, vel=85, low=31)
            rock_drums(arr, bar, bars, hats=0, kick=(0, 2), snare=(1, 3), vel=80, crash=False)
            melody(arr, "flute", labels, bar, rhythm=(0, 1, 2, 3), vel=75, seed=5, low=72)
        else:
            labels = lay_chords(arr, chorus, bar, bars)
            rock_drums(arr, bar, bars, hats=0.5, kick=(0, 1.5, 2), snare=(1, 3), vel=115)
            bass_line(arr, "bass", labels, bar, pattern=tuple(i / 2 for i in range(8)),
                      dur=0.4, vel=105, low=31)
            pad_chords(arr, "strings", labels, bar, low=55, vel=85)
            block_chords(arr, "organ", labels, bar, low=60, vel=80, pattern=[0, 1, 2, 3])
            melody(arr, "brass", labels, bar, rhythm=(0, 1, 1.5, 2, 3), vel=100, seed=6, low=67)
        bar += bars
    return arr


def fast_160() -> Arrangement:
    """Fast rock at 160 BPM (it must not be halved): kick 1 and 3, snare 2 and 4, eighth-note
    bass and guitar chords."""
    arr = Arrangement("fast_160", n_beats=80, tempo=160)
    prog = ["E:maj", "C#:min", "A:maj", "B:maj"]
    labels = lay_chords(arr, prog, 0, 20)
    rock_drums(arr, 0, 20, hats=0.5, kick=(0, 2), snare=(1, 3), vel=110)
    bass_line(arr, "bass", labels, 0, pattern=tuple(i / 2 for i in range(8)), dur=0.4, vel=95,
              low=28)
    block_chords(arr, "steel", labels, 0, low=52, vel=85, pattern=[0, 1, 2, 3])
    pad_chords(arr, "organ", labels, 0, low=64, vel=50)
    return arr


def crescendo_120() -> Arrangement:
    """A long crescendo, 120 BPM: a soft intro (A, 4 bars), then one 16-bar section (B) whose
    band swells bar by bar from a whisper to full force, and a loud close (C, 4 bars): the
    loudness rises inside a section, and inside each action the choreographer gives it."""
    arr = Arrangement("crescendo_120", n_beats=24 * 4, tempo=120)
    prog = ["A:min", "F:maj", "C:maj", "G:maj"]
    arr.section(arr.bar(0), "A")
    labels = lay_chords(arr, prog, 0, 4)
    pad_chords(arr, "strings", labels, 0, low=57, vel=40)
    arpeggio(arr, "piano", labels, 0, low=57, vel=45, step=1.0)
    arr.section(arr.bar(4), "B")
    for k in range(16):
        bar, share = 4 + k, k / 15
        (label,) = lay_chords(arr, prog[k % 4:] + prog[:k % 4], bar, 1)
        vel = int(round(35 + 85 * share))
        pad_chords(arr, "strings", [label], bar, low=57, vel=vel)
        arpeggio(arr, "piano", [label], bar, low=57, vel=min(vel + 5, 127), step=0.5)
        bass_line(arr, "bass", [label], bar, pattern=(0, 2), dur=1.8, vel=vel, low=33)
        rock_drums(arr, bar, 1, hats=0.5 if k >= 8 else 0, kick=(0, 2), snare=(1, 3), vel=vel, crash=False)
    arr.section(arr.bar(20), "C")
    labels = lay_chords(arr, prog, 20, 4)
    pad_chords(arr, "strings", labels, 20, low=57, vel=120)
    block_chords(arr, "organ", labels, 20, low=60, vel=100, pattern=[0, 1, 2, 3])
    bass_line(arr, "bass", labels, 20, pattern=tuple(i / 2 for i in range(8)), dur=0.4, vel=115, low=33)
    rock_drums(arr, 20, 4, hats=0.5, kick=(0, 1.5, 2), snare=(1, 3), vel=120)
    return arr


def bridge_112() -> Arrangement:
    """Loud, quiet, loud at 112 BPM: a full band (A, 8 bars), a softer bridge of piano, pad and
    bass without drums (B, 8 bars), the band again (A, 8 bars)."""
    arr = Arrangement("bridge_112", n_beats=24 * 4, tempo=112)
    loud, soft = ["D:maj", "B:min", "G:maj", "A:maj"], ["E:min", "C:maj", "G:maj", "D:maj"]
    for letter, bar in (("A", 0), ("B", 8), ("A", 16)):
        arr.section(arr.bar(bar), letter)
        if letter == "A":
            labels = lay_chords(arr, loud, bar, 8)
            rock_drums(arr, bar, 8, hats=0.5, kick=(0, 2, 2.5), snare=(1, 3), vel=115)
            bass_line(arr, "bass", labels, bar, pattern=tuple(i / 2 for i in range(8)), dur=0.4, vel=105, low=33)
            block_chords(arr, "steel", labels, bar, low=55, vel=95, pattern=[0, 1, 2, 3])
            melody(arr, "lead", labels, bar, rhythm=(0, 1, 1.5, 2, 3), vel=95, seed=3, low=67)
        else:
            labels = lay_chords(arr, soft, bar, 8)
            arpeggio(arr, "piano", labels, bar, low=55, vel=80, step=0.5)
            pad_chords(arr, "pad", labels, bar, low=60, vel=70)
            bass_line(arr, "fretless", labels, bar, pattern=(0,), dur=3.8, vel=70, low=33)
    return arr


#: Songs of strong loudness contrast for the choreographer's bench and tests (not in the scored
#: beat and chord set).
CONTRAST_SONGS = {f.__name__: f for f in (crescendo_120, bridge_112)}


SONGS = {f.__name__: f for f in (piano_90, band_110, dance_128, waltz_108, funk_100,
                                 tempo_change, silent_intro, strings_84, melodic_120, ballad_72,
                                 sections_126, fast_160)}


# ------------------------------------------------------------------------------------------
# Rendering and the Song record
# ------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Song:
    """A rendered song and its true annotations (all in seconds)."""

    name: str
    path: Path
    beats: np.ndarray  # (B,)
    downbeats: np.ndarray  # (D,)
    beats_per_bar: int
    chord_intervals: np.ndarray  # (C, 2)
    chord_labels: list[str]
    sections: list[tuple[float, str]]  # (start s, letter)
    tempo_bpm: float  # median true tempo


def have_renderer() -> bool:
    return shutil.which("fluidsynth") is not None and SOUNDFONT.exists()


@functools.lru_cache(maxsize=1)
def _fluidsynth_version() -> str:
    r = subprocess.run(["fluidsynth", "--version"], capture_output=True, text=True, timeout=30)
    return r.stdout.splitlines()[0] if r.stdout else "unknown"


def _cache_root() -> Path:
    import swarmgpt

    return Path(os.environ.get("SWARMGPT_TEST_SONGS") or swarmgpt.CACHE_DIR / "test-songs")


def render(arr: Arrangement, cache: Path | None = None, rate: int = RENDER_RATE,
           tail: float = 1.5) -> Path:
    """Render ``arr`` to a WAV (16-bit, stereo, ``rate`` Hz) and return its path.

    Cached by the MIDI bytes, sound font and fluidsynth version; written atomically.
    """
    if not have_renderer():
        raise RuntimeError("needs fluidsynth and /usr/share/sounds/sf2/FluidR3_GM.sf2 "
                           "(apt-get install fluidsynth fluid-soundfont-gm)")
    buf = io.BytesIO()
    arr.to_midi().write(buf)
    midi = buf.getvalue()
    key = hashlib.sha256(midi + f"{SOUNDFONT.stat().st_size}|{_fluidsynth_version()}|{rate}|"
                         f"{tail}|v1".encode()).hexdigest()[:16]
    root = Path(cache) if cache else _cache_root()
    root.mkdir(parents=True, exist_ok=True)
    out = root / f"{arr.name}-{key}.wav"
    if out.exists():
        return out
    mid = root / f".{arr.name}-{key}.{os.getpid()}.mid"
    raw = root / f".{arr.name}-{key}.{os.getpid()}.raw.wav"
    tmp = root / f".{arr.name}-{key}.{os.getpid()}.wav"
    try:
        mid.write_bytes(midi)
        subprocess.run(["fluidsynth", "-ni", "-q", "-g", "0.5", "-r", str(rate), "-T", "wav",
                        "-F", str(raw), str(SOUNDFONT), str(mid)],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       timeout=300)
        import soundfile as sf

        y, sr = sf.read(raw, dtype="float32", always_2d=True)
        end = int((arr.time(arr.n_beats) + tail) * sr)
        y = y[:end]
        peak = float(np.abs(y).max()) or 1.0
        sf.write(tmp, (y * (0.7 / peak)).astype(np.float32), sr, subtype="PCM_16", format="WAV")
        os.replace(tmp, out)
    finally:
        for p in (mid, raw, tmp):
            p.unlink(missing_ok=True)
    return out


def song_from(arr: Arrangement, path: Path) -> Song:
    intervals, labels = arr.chord_truth()
    beats = arr.beat_times()
    return Song(name=arr.name, path=path, beats=beats, downbeats=arr.downbeat_times(),
                beats_per_bar=arr.beats_per_bar, chord_intervals=intervals,
                chord_labels=labels,
                sections=[(arr.time(b), s) for b, s in arr.sections],
                tempo_bpm=float(60.0 / np.median(np.diff(beats))))


def get_song(name: str, cache: Path | None = None) -> Song:
    """A song of :data:`SONGS` or :data:`CONTRAST_SONGS`, rendered (cached)."""
    arr = {**SONGS, **CONTRAST_SONGS}[name]()
    return song_from(arr, render(arr, cache))


def song_set(cache: Path | None = None) -> list[Song]:
    """Every song in :data:`SONGS`, rendered (cached)."""
    return [get_song(name, cache) for name in SONGS]


# ------------------------------------------------------------------------------------------
# Scores
# ------------------------------------------------------------------------------------------

def score_beats(song: Song, beat_times: np.ndarray) -> float:
    """mir_eval beat F-measure, 70 ms window, over the whole song (no trimming)."""
    import mir_eval

    return float(mir_eval.beat.f_measure(song.beats, np.asarray(beat_times, float), 0.07))


def score_chords(song: Song, beat_times: np.ndarray, beat_chords, duration: float) -> float:
    """mir_eval ``majmin`` duration-weighted overlap of per-beat chords against the truth.

    The estimate holds ``N`` before the first beat and each beat's label until the next beat
    (the last until ``duration``); it is scored over the reference's span.
    """
    import mir_eval

    t = np.asarray(beat_times, float)
    starts = np.concatenate([[0.0], t])
    ends = np.concatenate([t, [max(duration, t[-1] + 1e-3)]])
    est_int = np.stack([starts, ends], 1)
    est_lab = ["N"] + list(beat_chords)
    keep = est_int[:, 1] > est_int[:, 0]
    est_int, est_lab = est_int[keep], [l for l, k in zip(est_lab, keep) if k]
    ref_int, ref_lab = song.chord_intervals, song.chord_labels
    est_int, est_lab = mir_eval.util.adjust_intervals(
        est_int, est_lab, ref_int.min(), ref_int.max(), mir_eval.chord.NO_CHORD,
        mir_eval.chord.NO_CHORD)
    intervals, ref_l, est_l = mir_eval.util.merge_labeled_intervals(ref_int, ref_lab, est_int,
                                                                    est_lab)
    durations = mir_eval.util.intervals_to_durations(intervals)
    comparisons = mir_eval.chord.majmin(ref_l, est_l)
    return float(mir_eval.chord.weighted_accuracy(comparisons, durations))


# ------------------------------------------------------------------------------------------
# Synthetic signals (no fluidsynth needed): clicks on the beats, additive triads per bar
# ------------------------------------------------------------------------------------------

def synth(bpm: float = 120.0, chords=("C:maj", "A:min", "F:maj", "G:maj"), bars: int = 8,
          beats_per_bar: int = 4, sr: int = 22050, lead_in: float = 0.0, seed: int = 0,
          amplitude: float = 0.5) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float, str]]]:
    """A mono test signal: a kick-like click on every beat (accented on downbeats) and a
    sustained triad with harmonics per bar, cycling ``chords``.

    Returns:
        ``(y, beat_times, chord_spans)``: y float32 shape (n,), beats (B,) s, and
        ``(start, end, label)`` per bar.
    """
    rng = np.random.default_rng(seed)
    period = 60.0 / bpm
    n_beats = bars * beats_per_bar
    beats = lead_in + period * np.arange(n_beats)
    total = lead_in + period * n_beats + 0.5
    n = int(total * sr)
    y = np.zeros(n, np.float64)
    t_click = np.arange(int(0.08 * sr)) / sr
    click = np.sin(2 * np.pi * 70 * t_click) * np.exp(-t_click * 40)
    click[: int(0.004 * sr)] += rng.standard_normal(int(0.004 * sr)) * 0.5
    for i, b in enumerate(beats):
        k = int(round(b * sr))
        seg = click * (1.0 if i % beats_per_bar == 0 else 0.6)
        y[k:k + seg.size] += seg[: max(0, n - k)]
    spans = []
    for bar in range(bars):
        label = chords[bar % len(chords)]
        s, e = lead_in + bar * beats_per_bar * period, lead_in + (bar + 1) * beats_per_bar * period
        spans.append((s, e, label))
        a, z = int(s * sr), int(e * sr)
        t = np.arange(z - a) / sr
        env = np.minimum(1.0, t / 0.02) * np.exp(-t * 0.8)
        for pc in chord_pitches(label):
            f0 = 440.0 * 2 ** ((pc - 9) / 12) / 2  # octave 3-4
            for h, w in ((1, 1.0), (2, 0.5), (3, 0.25), (4, 0.12)):
                y[a:z] += 0.12 * w * env * np.sin(2 * np.pi * f0 * h * t)
    y *= amplitude / np.abs(y).max()
    return y.astype(np.float32), beats, spans
