"""The show library on disk, shared by the CLI and the web app, with every name checked.

Layout under the library folder (``shows/`` by default, where ``swarmgpt demo`` and
``swarmgpt create --out shows/NAME`` write)::

    <name>/                show folders (swarmgpt.show format), directly in the library
    <name>/exports/        what `swarmgpt export` and the web app's export write (one place),
                           with export.json: which version each format's files are of
    .songs/<id>            uploaded songs, named by content: <sha256[:16]>.<ext>
    .songs/<id>.json       {"name": the uploader's file name, for display only}
    .import-*/             an import being unpacked (removed when it ends)

A show name starts with a letter or digit, so ``.songs`` can never be a show. Libraries in the
earlier web layout (``shows/<name>/`` and ``songs/`` inside the library) are still read: their
shows are listed and opened, their songs offered; everything new is written in the layout above.

Names that come from a browser never reach the file system unchecked: show names must match
:data:`SHOW_NAME`, song ids must match :data:`SONG_ID`, and every resolved path is checked to lie
inside the library.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import tempfile
import uuid
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any, BinaryIO

from swarmgpt.errors import SwarmGPTError
from swarmgpt.atomic import write_atomic

#: Where `swarmgpt export` (without --out) and the web app's export job write a show's files.
EXPORTS = "exports"
EXPORT_RECORD = "export.json"
SHOW_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9 _.-]{0,63}")
SONG_ID = re.compile(r"[0-9a-f]{16}\.(wav|flac|ogg|mp3)")
AUDIO_TYPES = (".wav", ".flac", ".ogg", ".mp3")
DEFAULT_MAX_UPLOAD_BYTES = 50_000_000  # the CLI's --max-upload-mb 50
_READ_BLOCK = 1 << 20


class RequestError(SwarmGPTError):
    """A request the web app cannot serve; ``status`` is its HTTP status code."""

    status = 400


class NotFoundError(RequestError):
    status = 404


class ConflictError(RequestError):
    status = 409


class TooLargeError(RequestError):
    status = 413


def check_show_name(name: str) -> str:
    """``name`` if it is a safe show name, else a RequestError saying what is allowed."""
    if not isinstance(name, str) or not SHOW_NAME.fullmatch(name) or ".." in name:
        raise RequestError(f"show name {name!r}: use 1-64 letters, digits, spaces, '_', '-' or '.', "
                           "starting with a letter or digit (no '..', no '/')")
    return name


def audio_type(head: bytes) -> str | None:
    """The audio container the first bytes of a file announce (".wav", ...), or None."""
    if head[:4] == b"RIFF" and head[8:12] == b"WAVE":
        return ".wav"
    if head[:4] == b"fLaC":
        return ".flac"
    if head[:4] == b"OggS":
        return ".ogg"
    if head[:3] == b"ID3" or (len(head) > 1 and head[0] == 0xFF and head[1] & 0xE0 == 0xE0):
        return ".mp3"
    return None


def _display_name(filename: str | None, default: str) -> str:
    """The last part of an uploaded file's name, for messages (never a path)."""
    return Path(str(filename or default).replace("\\", "/")).name[:120] or default


def exports_record(out: Path) -> dict[str, Any]:
    """What ``out/export.json`` says: per format, the version its files are of, when they
    were written and which files (a folder's files by the folder, ``"crazyswarm/"``)."""
    try:
        record = json.loads((Path(out) / EXPORT_RECORD).read_text())
        if isinstance(record.get("formats"), dict):
            return record
    except (OSError, ValueError, AttributeError):
        pass  # none yet, or not ours: the files are listed without a version
    return {"format": "swarmgpt.exports/1", "formats": {}}


def record_exports(show_folder: Path, out: Path, version: int | None,
                   files: dict[str, list[Path]]) -> None:
    """Note in ``out/export.json`` which version of the show each exported format is of.

    Args:
        show_folder: the show exported.
        out: the exports folder written.
        version: the version exported; None is the current one.
        files: the paths written, per format (``pipeline.export_show(...).files``).
    """
    from swarmgpt.show import now_iso

    if version is None:
        version = int(json.loads((Path(show_folder) / "show.json").read_text())["current_version"])
    out = Path(out).resolve()
    record = exports_record(out)
    created = now_iso()
    for name, paths in files.items():
        entries = set()
        for path in paths:
            parts = Path(path).resolve().relative_to(out).parts
            entries.add(parts[0] + "/" if len(parts) > 1 else parts[0])
        record["formats"][name] = {"version": int(version), "created": created, "files": sorted(entries)}
    write_atomic(out / EXPORT_RECORD, json.dumps(record, indent=1) + "\n")


def exported_version(record: dict[str, Any], relative: Path) -> tuple[str | None, int | None]:
    """(format, version) that ``relative`` (a path inside the exports folder) was written
    for, per :func:`exports_record`'s record; (None, None) when the record does not name it."""
    entry = relative.parts[0] + "/" if len(relative.parts) > 1 else relative.name
    for name, written in record["formats"].items():
        if entry in written.get("files", ()):
            return name, written.get("version")
    return None, None


class Library:
    """Shows and uploaded songs under one folder (see the module docstring for the layout)."""

    def __init__(self, root: str | Path, max_upload_bytes: int = DEFAULT_MAX_UPLOAD_BYTES):
        self.root = Path(root).resolve()
        if (self.root / "show.json").is_file():
            raise RequestError(f"library {Path(root).name!r}: is a show folder, not a library; "
                               "give the folder that holds it")
        self.songs = self.root / ".songs"
        self.max_upload_bytes = int(max_upload_bytes)
        self.songs.mkdir(parents=True, exist_ok=True)

    @property
    def _legacy_shows(self) -> Path:
        return self.root / "shows"

    @property
    def _song_folders(self) -> tuple[Path, ...]:
        return (self.songs, self.root / "songs")

    # --- shows ---------------------------------------------------------------------------

    def _located(self, name: str) -> Path:
        """Where show ``name`` lives: directly in the library, else in the earlier layout."""
        for parent in (self.root, self._legacy_shows):
            folder = (parent / name).resolve()
            if folder.parent != parent:
                raise RequestError(f"show name {name!r}: not a name inside the library")
            if (folder / "show.json").is_file():
                return folder
        return (self.root / name).resolve()

    def show_folder(self, name: str, must_exist: bool = True) -> Path:
        folder = self._located(check_show_name(name))
        if must_exist and not (folder / "show.json").is_file():
            raise NotFoundError(f"show {name!r}: no such show in the library")
        if not must_exist and folder.exists():
            raise ConflictError(f"show {name!r}: already exists; pick another name")
        return folder

    def show_names(self) -> list[str]:
        names = set()
        for parent in (self.root, self._legacy_shows):
            if parent.is_dir():
                names.update(p.name for p in parent.iterdir()
                             if SHOW_NAME.fullmatch(p.name) and (p / "show.json").is_file())
        return sorted(names)

    def rename(self, name: str, new_name: str) -> Path:
        source = self.show_folder(name)
        target = self.show_folder(new_name, must_exist=False)
        source.rename(target)
        return target

    def delete(self, name: str) -> None:
        """Remove a show: first out of the library in one rename (so it is gone for every
        request at once), then from the disk. A background preview build may still be writing
        its temporary file into it; that file vanishing under rmtree is not an error."""
        folder = self.show_folder(name)
        trash = folder.with_name(f".deleted-{uuid.uuid4().hex[:8]}-{folder.name}")
        folder.rename(trash)
        shutil.rmtree(trash, ignore_errors=True)
        shutil.rmtree(trash, ignore_errors=True)  # anything a writer renamed in meanwhile

    def import_zip(self, stream: BinaryIO, filename: str, name: str | None,
                   max_bytes: int) -> str:
        """Add a show folder sent as a ZIP (as ``download/show.zip`` gives it) to the library.

        The archive is unpacked into a hidden folder of the library, checked to load as a show,
        and only then renamed into place: a bad archive leaves nothing behind.

        Args:
            stream: the ZIP's bytes.
            filename: the uploader's file name, for messages.
            name: the show's name in the library; None takes the archive's top folder name.
            max_bytes: largest archive, and largest unpacked size, accepted.

        Returns:
            the name the show got.
        """
        from swarmgpt.errors import ShowError
        from swarmgpt.show import load_show

        display = _display_name(filename, "upload.zip")
        with tempfile.TemporaryDirectory(dir=self.root, prefix=".import-") as scratch:
            archive_path = Path(scratch) / "archive.zip"
            with archive_path.open("wb") as out:
                size = 0
                while block := stream.read(_READ_BLOCK):
                    size += len(block)
                    if size > max_bytes:
                        raise TooLargeError(f"import {display!r}: larger than the limit of "
                                            f"{max_bytes / 1e6:.1f} MB")
                    out.write(block)
            try:
                archive = zipfile.ZipFile(archive_path)
            except zipfile.BadZipFile:
                raise RequestError(f"import {display!r}: not a ZIP archive") from None
            with archive:
                members = [m for m in archive.infolist() if not m.is_dir()]
                manifests = [m.filename for m in members if PurePosixPath(m.filename).name == "show.json"]
                if len(manifests) != 1:
                    raise RequestError(f"import {display!r}: holds {len(manifests)} show.json "
                                       "files; send one show folder as a ZIP")
                top = PurePosixPath(manifests[0]).parent
                if sum(m.file_size for m in members) > max_bytes:
                    raise TooLargeError(f"import {display!r}: unpacks to more than "
                                        f"{max_bytes / 1e6:.1f} MB")
                unpacked = Path(scratch) / "show"
                for member in members:
                    inner = PurePosixPath(member.filename)
                    if inner.is_absolute() or ".." in inner.parts or "\\" in member.filename:
                        raise RequestError(f"import {display!r}: entry {member.filename!r} "
                                           "points outside the show folder")
                    if top.parts and inner.parts[:len(top.parts)] != top.parts:
                        continue  # beside the show folder: not part of it
                    target = unpacked.joinpath(*inner.parts[len(top.parts):])
                    target.parent.mkdir(parents=True, exist_ok=True)
                    with archive.open(member) as source, target.open("wb") as sink:
                        shutil.copyfileobj(source, sink)
            try:
                load_show(unpacked)
            except ShowError as exc:
                problem = str(exc).replace(str(unpacked) + "/", "").replace(str(unpacked), "the folder")
                raise RequestError(f"import {display!r}: not a complete show folder ({problem})") from None
            chosen = name if name else (top.name if top.parts else Path(display).stem)
            target = self.show_folder(chosen, must_exist=False)
            unpacked.rename(target)
        return chosen

    # --- songs ---------------------------------------------------------------------------

    def song_path(self, song_id: str) -> Path:
        if not isinstance(song_id, str) or not SONG_ID.fullmatch(song_id):
            raise RequestError(f"song {song_id!r}: not a song id from this server")
        for folder in self._song_folders:
            if (folder / song_id).is_file():
                return folder / song_id
        raise NotFoundError(f"song {song_id!r}: no such uploaded song")

    def song_name(self, song_id: str) -> str:
        """The name the uploader gave the song (what messages about it should say)."""
        label = self.song_path(song_id).with_name(f"{song_id}.json")
        try:
            return str(json.loads(label.read_text())["name"])
        except (OSError, ValueError, KeyError, TypeError):
            return song_id

    def uploaded_songs(self) -> list[dict[str, Any]]:
        found: dict[str, dict[str, Any]] = {}
        for folder in self._song_folders:
            if not folder.is_dir():
                continue
            for path in sorted(folder.iterdir()):
                if SONG_ID.fullmatch(path.name) and path.name not in found:
                    found[path.name] = {"id": path.name, "name": self.song_name(path.name),
                                        "bytes": path.stat().st_size}
        return [found[key] for key in sorted(found)]

    def save_upload(self, stream: BinaryIO, filename: str) -> dict[str, Any]:
        """Store an uploaded song under its content hash, after checking size and type.

        The upload is read in blocks and refused as soon as it passes the size limit; its type
        is read from its first bytes, and must match the file name's extension.
        """
        display = _display_name(filename, "upload")
        extension = Path(display).suffix.lower()
        if extension not in AUDIO_TYPES:
            raise RequestError(f"upload {display!r}: not an audio file; send one of "
                               f"{', '.join(AUDIO_TYPES)}")
        digest = hashlib.sha256()
        size = 0
        with tempfile.NamedTemporaryFile(dir=self.songs, prefix=".upload.", delete=False) as tmp:
            try:
                head = b""
                while block := stream.read(_READ_BLOCK):
                    size += len(block)
                    if size > self.max_upload_bytes:
                        raise TooLargeError(f"upload {display!r}: larger than the limit of "
                                            f"{self.max_upload_bytes / 1e6:.1f} MB")
                    if len(head) < 16:
                        head = (head + block)[:16]
                    digest.update(block)
                    tmp.write(block)
                found = audio_type(head)
                if found is None:
                    raise RequestError(f"upload {display!r}: its content is not WAV, FLAC, OGG or "
                                       "MP3 audio")
                if found != extension:
                    raise RequestError(f"upload {display!r}: named {extension} but its content "
                                       f"is {found[1:].upper()}")
            except BaseException:
                Path(tmp.name).unlink(missing_ok=True)
                raise
        song_id = f"{digest.hexdigest()[:16]}{extension}"
        Path(tmp.name).replace(self.songs / song_id)
        write_atomic(self.songs / f"{song_id}.json", json.dumps({"name": display}))
        return {"id": song_id, "name": display, "bytes": size}
