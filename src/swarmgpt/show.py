"""The show bundle and its folder format.

A show folder (``swarmgpt create … --out DIR``) holds everything needed to re-check, re-fly,
refine and export a show::

    DIR/
      show.json                 the manifest: which files below make up the show, the current
                                version, the version list. It is the only commit point.
      song-<sha>.<ext>          a copy of the song
      config-<g>.json           the SwarmConfig (SwarmConfig.to_dict)
      analysis-<g>.json         the MusicAnalysis (documented in swarmgpt.music.types)
      session-<g>-<k>.json      the design conversation and every design version, when a
                                language model designed it (swarmgpt.choreo.DesignSession)
      versions/<g>-v001/
        choreography.json       the public choreography file (swarmgpt.motion.types)
        reference.npz           Reference arrays: t (T,), pos/vel (N, T, 3), waypoint_* …
        trajectories.npz        Trajectories arrays: t (T,), pos/vel/acc (N, T, 3), ref_pos …
        certificate.json        the SafetyReport of trajectories.npz
        brief.json              the brief report, when a model designed it: request, reading,
                                changed, targets (name, scope, asked, got, ok, numbers),
                                unchanged_parts (swarmgpt.choreo.DesignResult.brief)
        simulation.npz/.json    the crazyflow rollout, once `swarmgpt simulate` ran
      versions/<g>-v002/ …
      exports/                  written by `swarmgpt export`

``<g>`` is the show's generation: a fresh token each time ``create`` writes the folder, so a new
show never overwrites the files of the one it replaces. Every file is written under a temporary
name and renamed; a version folder is complete before it is renamed into ``versions/``; the
manifest is written last, and only then are the files it no longer names removed. A run killed
at any point leaves a manifest that names complete files: the folder always loads its last good
state. Always go through :func:`load_show`; never assume a file name.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import shutil
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from swarmgpt.atomic import atomic_folder, write_atomic
from swarmgpt.config import SwarmConfig, config_from_dict
from swarmgpt.errors import ShowError
from swarmgpt.motion.types import Action, Choreography, Reference, Waypoint
from swarmgpt.music.types import MusicAnalysis
from swarmgpt.safety.types import SafetyReport, Trajectories

FORMAT = "swarmgpt.show/1"


@dataclasses.dataclass(frozen=True, eq=False)
class ShowVersion:
    """One design of the show and what the pipeline made of it."""

    number: int
    choreography: Choreography
    reference: Reference
    trajectories: Trajectories
    report: SafetyReport
    note: str = ""  # how this version came to be ("choreography file x.json", "refine: higher")
    created: str = ""  # ISO 8601, UTC
    design_version: int | None = None  # index of this design in the session, if a model made it
    #: What the pipeline changed after a failed certificate, one line each with its reason
    #: ("the form_grid change ending at beat 48 got 4 more beats: drones 117, 125 missed it ...").
    repairs: tuple[str, ...] = ()
    brief: dict | None = None  # the brief report (asked -> got per target), if a model made it


@dataclasses.dataclass(frozen=True, eq=False)
class Show:
    """A song, a swarm, the conversation and the current version, with the version list."""

    folder: Path
    song: Path
    analysis: MusicAnalysis
    config: SwarmConfig
    current: ShowVersion
    versions: tuple[dict[str, Any], ...]  # manifest entries of every version, oldest first
    session: dict[str, Any] | None = None  # DesignSession.to_dict() when a model designed it
    title: str = ""  # the song's original file name, without its suffix

    @property
    def conversation(self) -> list[dict[str, Any]]:
        """The messages exchanged with the language model, oldest first."""
        return list(self.session["messages"]) if self.session else []


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


# --- atomic writes -------------------------------------------------------------------------

def _json(data: Any) -> str:
    return json.dumps(data, indent=1, allow_nan=False) + "\n"


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


# --- choreography (de)serialisation without validation (validation is the motion stage's) --

def choreography_from_dict(data: dict[str, Any]) -> Choreography:
    """Rebuild a Choreography saved by :meth:`Choreography.to_dict` (already validated)."""
    actions = tuple(
        Action(a["primitive"], a["drones"] if isinstance(a["drones"], str) else tuple(a["drones"]),
               int(a["start_beat"]), int(a["end_beat"]), dict(a["params"]))
        for a in data.get("actions", []))
    waypoints = tuple(Waypoint(int(w["beat"]), np.asarray(w["positions"], dtype=float))
                      for w in data.get("waypoints", []))
    return Choreography(data["modality"], actions, waypoints, data.get("reading", ""),
                        dict(data.get("lights", {})))


# --- saving --------------------------------------------------------------------------------

def _new_generation() -> str:
    return uuid.uuid4().hex[:8]


def _write_version_folder(folder: Path, dirname: str, version: ShowVersion) -> None:
    """Write a complete version folder under a temporary name, then rename it into place."""
    with atomic_folder(folder / "versions" / dirname) as staging:
        (staging / "choreography.json").write_text(_json(version.choreography.to_dict()))
        (staging / "reference.npz").write_bytes(_npz_bytes(version.reference.arrays()))
        (staging / "trajectories.npz").write_bytes(_npz_bytes(version.trajectories.arrays()))
        (staging / "certificate.json").write_text(_json(version.report.to_dict()))
        if version.brief is not None:
            (staging / "brief.json").write_text(_json(version.brief))


def _manifest_entry(version: ShowVersion, dirname: str) -> dict[str, Any]:
    return {"version": version.number, "dir": dirname, "created": version.created,
            "note": version.note, "modality": version.choreography.modality,
            "safe": version.report.safe, "on_beat": version.report.on_beat,
            "min_scaled_distance": version.report.min_scaled_distance,
            "design_version": version.design_version, "repairs": list(version.repairs)}


def _commit(folder: Path, manifest: dict[str, Any]) -> None:
    """Write the manifest (the commit), then remove the files it no longer names."""
    write_atomic(folder / "show.json", _json(manifest))
    named = {manifest["song"], manifest["config"], manifest["analysis"], manifest.get("session")}
    for path in folder.iterdir():
        if path.is_file() and path.name not in named and path.name.startswith(
                ("song-", "config-", "analysis-", "session-")):
            path.unlink(missing_ok=True)
    kept = {entry["dir"] for entry in manifest["versions"]}
    for path in (folder / "versions").iterdir():
        if path.name not in kept:
            shutil.rmtree(path, ignore_errors=True)


def save_new_show(folder: Path, song: Path, analysis: MusicAnalysis, config: SwarmConfig,
                  version: ShowVersion, session: dict[str, Any] | None = None) -> Show:
    """Create ``folder`` with its first version, or replace the show in it (atomically)."""
    folder = Path(folder)
    if folder.exists() and any(folder.iterdir()) and not (folder / "show.json").exists():
        raise ShowError(f"{folder}: exists and is not a show folder; refusing to write into it")
    folder.mkdir(parents=True, exist_ok=True)
    generation = _new_generation()
    song_name = f"song-{analysis.sha256[:12] or _new_generation()}{Path(song).suffix.lower()}"
    if not (folder / song_name).exists():
        write_atomic(folder / song_name, Path(song))
    manifest = {"format": FORMAT, "generation": generation, "title": Path(song).stem, "song": song_name,
                "song_sha256": analysis.sha256,
                "config": f"config-{generation}.json", "analysis": f"analysis-{generation}.json",
                "session": f"session-{generation}-1.json" if session is not None else None}
    write_atomic(folder / manifest["config"], _json(config.to_dict()))
    write_atomic(folder / manifest["analysis"], analysis.to_json())
    if session is not None:
        write_atomic(folder / manifest["session"], _json(session))
    dirname = f"{generation}-{_version_dirname(version.number)}"
    _write_version_folder(folder, dirname, version)
    manifest.update(current_version=version.number, versions=[_manifest_entry(version, dirname)])
    _commit(folder, manifest)
    return load_show(folder)


def _version_dirname(number: int) -> str:
    return f"v{number:03d}"


def _manifest(show: Show) -> dict[str, Any]:
    return _read_json(show.folder / "show.json")


def _with_session(show: Show, manifest: dict[str, Any], session: dict[str, Any], tag: str) -> None:
    name = f"session-{manifest['generation']}-{tag}.json"
    write_atomic(show.folder / name, _json(session))
    manifest["session"] = name


def add_version(show: Show, version: ShowVersion, session: dict[str, Any] | None = None) -> Show:
    """Add ``version`` to a saved show and make it current (``session``: the updated design
    session, saved with it)."""
    manifest = _manifest(show)
    dirname = f"{manifest['generation']}-{_version_dirname(version.number)}"
    _write_version_folder(show.folder, dirname, version)
    if session is not None:
        _with_session(show, manifest, session, str(version.number))
    manifest["versions"] = [e for e in manifest["versions"] if e["version"] != version.number]
    manifest["versions"].append(_manifest_entry(version, dirname))
    manifest["current_version"] = version.number
    _commit(show.folder, manifest)
    return load_show(show.folder)


def version_folder(show: Show) -> Path:
    """The folder of the show's current version."""
    entry = next(e for e in show.versions if e["version"] == show.current.number)
    return show.folder / "versions" / entry["dir"]


def save_version_extra(show: Show, name: str, data: bytes | str | dict[str, np.ndarray]) -> Path:
    """Store a derived result (a simulation) beside the current version: bytes/str as they are,
    a dict of arrays as ``.npz``."""
    path = version_folder(show) / name
    write_atomic(path, _npz_bytes(data) if isinstance(data, dict) else data)
    return path


def save_session(show: Show, session: dict[str, Any]) -> None:
    """Keep the conversation of a design attempt that produced no new version."""
    manifest = _manifest(show)
    _with_session(show, manifest, session, _new_generation())
    _commit(show.folder, manifest)


def select_version(show: Show, number: int) -> Show:
    """Make an earlier version current again (undo is one call)."""
    if number not in [e["version"] for e in show.versions]:
        known = ", ".join(str(e["version"]) for e in show.versions)
        raise ShowError(f"{show.folder}: no version {number} (versions: {known})")
    manifest = _manifest(show)
    manifest["current_version"] = number
    _commit(show.folder, manifest)
    return load_show(show.folder)


# --- loading -------------------------------------------------------------------------------

def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ShowError(f"{path}: missing; not a complete show folder") from None
    except (OSError, ValueError) as exc:
        raise ShowError(f"{path}: unreadable: {exc}") from None


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise ShowError(f"{path}: missing; not a complete show folder") from None
    except (OSError, ValueError) as exc:
        raise ShowError(f"{path}: unreadable: {exc}") from None


def load_version(folder: Path, entry: dict[str, Any]) -> ShowVersion:
    vdir = Path(folder) / "versions" / entry["dir"]
    try:
        return ShowVersion(
            number=int(entry["version"]),
            choreography=choreography_from_dict(_read_json(vdir / "choreography.json")),
            reference=Reference.from_arrays(_read_npz(vdir / "reference.npz")),
            trajectories=Trajectories.from_arrays(_read_npz(vdir / "trajectories.npz")),
            report=SafetyReport.from_dict(_read_json(vdir / "certificate.json")),
            note=entry.get("note", ""), created=entry.get("created", ""),
            design_version=entry.get("design_version"), repairs=tuple(entry.get("repairs", ())),
            brief=_read_json(vdir / "brief.json") if (vdir / "brief.json").is_file() else None)
    except (KeyError, TypeError) as exc:
        raise ShowError(f"{vdir}: incomplete or from another version of swarmgpt ({exc})") from None


def load_show(folder: str | Path, version: int | None = None) -> Show:
    """Load a show folder; ``version`` picks a version other than the current one.

    Raises:
        ShowError: the folder is missing, incomplete, or not a show.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ShowError(f"{folder}: no such show folder")
    manifest = _read_json(folder / "show.json")
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise ShowError(f"{folder}/show.json: not a {FORMAT} manifest")
    missing = {"song", "config", "analysis", "current_version", "versions"} - set(manifest)
    if missing:
        raise ShowError(f"{folder}/show.json: lacks {sorted(missing)}; written by an older swarmgpt? "
                        "Create the show again")
    entries = tuple(manifest["versions"])
    number = int(version if version is not None else manifest["current_version"])
    entry = next((e for e in entries if e["version"] == number), None)
    if entry is None:
        raise ShowError(f"{folder}: no version {number} (versions: {[e['version'] for e in entries]})")
    try:
        analysis = MusicAnalysis.from_dict(_read_json(folder / manifest["analysis"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise ShowError(f"{folder}: invalid analysis ({exc})") from None
    config = config_from_dict(_read_json(folder / manifest["config"]), source=f"{folder}/{manifest['config']}")
    session = _read_json(folder / manifest["session"]) if manifest.get("session") else None
    return Show(folder=folder, song=folder / manifest["song"], analysis=analysis, config=config,
                current=load_version(folder, entry), versions=entries, session=session,
                title=manifest.get("title", folder.name))
