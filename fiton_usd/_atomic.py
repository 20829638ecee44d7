"""Output files and folders: the one output policy, and atomic writes (temporary, then rename).

The policy, for every command that writes (and every library writer that takes
``force``):

- a path that does not exist, or an empty folder, is written;
- an output of the same kind that fiton wrote itself is replaced: a folder
  holding fiton's marker file (:data:`MARKER`) of that kind, or a file whose
  own marker (a layer's ``customLayerData``, an image's ``Software`` tag, a
  mesh's header comment) the writer recognises;
- anything else — an existing file where a folder is asked for, a folder where
  a file is asked for, a non-empty folder or a file fiton did not write, or
  fiton's output of another kind — is replaced only with ``force``; without it
  :class:`OutputConflictError` (exit 2) names the path and ``--force`` and
  nothing is touched;
- never, even with ``force``: replacing a folder that holds one of the run's
  inputs or the current working folder, or a file that is one of the inputs.

Writers that add files to a folder (render frames, catalogue garments) never
remove what else is there: the folder only has to be a folder, and each file
they would replace follows the rule above.

Replacing is atomic: files are written to a temporary sibling and renamed onto
the target; a folder is built as a temporary sibling and swapped in. A failed
or interrupted run leaves what was there before and no partial output.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import logging
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from ._version import __version__
from .errors import InputError, RunFailedError

log = logging.getLogger(__name__)

__all__ = [
    "MARKER", "OutputConflictError", "OutputWriteError",
    "check_output_file", "check_output_folder", "check_collection_folder", "staged_files", "folder_kind",
    "atomic_path", "atomic_directory", "atomic_write_bytes", "atomic_write_text",
]

#: The file inside every folder output that says fiton wrote it, and what kind of output it is.
MARKER = ".fiton-output.json"

#: How a writer tells its own earlier output: ``recognise(path) -> kind or None``.
Recogniser = Callable[[Path], "str | None"]

#: At most this many entries of a folder are quoted in an error.
_QUOTED_ENTRIES = 4

#: errno values that mean "the user pointed at a place they cannot write" (exit 2, not a failed run).
_USER_ERRNOS = {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EISDIR, errno.EEXIST,
                errno.ENOENT, errno.ENAMETOOLONG, errno.ELOOP, errno.EBUSY, errno.EXDEV}


class OutputConflictError(InputError):
    """The output path holds something the policy does not let this run replace (exit 2)."""


class OutputWriteError(RunFailedError):
    """The output could not be written (a full disk, an I/O error: exit 1; a read-only place: exit 2)."""

    def __init__(self, message: str, exit_code: int = 1):
        super().__init__(message)
        self.exit_code = exit_code


def write_error(exc: OSError, path: str | os.PathLike, what: str = "write", *,
                own_path: bool = False) -> OutputWriteError:
    """An :class:`OutputWriteError` for ``exc``, naming the path and the fix.

    ``own_path``: name ``path`` rather than the file the error names (a temporary sibling of it).
    """
    # a full or read-only disk is the output's problem, whichever file the call was at
    own_path = own_path or exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS)
    where = path if own_path or not exc.filename else exc.filename
    reason = exc.strerror or str(exc)
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        fix = "choose a folder you can write to, or change its permissions"
    elif exc.errno in (errno.ENOSPC, errno.EDQUOT):
        fix = "free some space, or write elsewhere"
    elif exc.errno == errno.ENAMETOOLONG:
        fix = "give a shorter path"
    else:
        fix = "check the path"
    code = 2 if exc.errno in _USER_ERRNOS else 1
    return OutputWriteError(f"cannot {what} {str(where)!r}: {reason}; {fix}. Nothing was written.", code)


def _flagged(flag: str, path: Path) -> str:
    return f"{flag} {str(path)!r}" if flag else repr(str(path))


def _entries(folder: Path) -> str:
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in folder.iterdir())
    shown = ", ".join(names[:_QUOTED_ENTRIES])
    return shown + (f", … ({len(names)} entries)" if len(names) > _QUOTED_ENTRIES else "")


def _marker(path: Path) -> dict | None:
    try:
        record = json.loads((path / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None
    if not isinstance(record, dict) or record.get("tool") != "fiton-usd" or not isinstance(record.get("kind"), str):
        return None
    return record


def folder_kind(path: str | os.PathLike) -> str | None:
    """The kind of fiton output the folder ``path`` holds, by its :data:`MARKER` (None: not fiton's)."""
    record = _marker(Path(path))
    return None if record is None else record["kind"]


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _contents(folder: Path) -> dict[str, str]:
    """Relative path → sha256 of every file below ``folder`` (the marker left out)."""
    return {p.relative_to(folder).as_posix(): _sha256(p) for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != MARKER}


def _not_written_by_fiton(folder: Path) -> list[str]:
    """Files below ``folder`` that its marker does not list as fiton wrote them: added, or changed since."""
    record = _marker(folder)
    written = record.get("files") if record else None
    if not isinstance(written, dict):
        return []  # written before markers listed their files: nothing to compare
    return [name + ("" if name not in written else " (changed)") for name, digest in _contents(folder).items()
            if written.get(name) != digest]


def _check_writable(path: Path) -> None:
    """Refuse before any work when the place ``path`` would be written in cannot be written.

    Raises:
        OutputWriteError: the nearest existing folder above ``path`` is read-only (exit 2).
    """
    place = path.parent if path.name else path
    while not place.exists() and place != place.parent:
        place = place.parent
    if place.is_dir() and not os.access(place, os.W_OK | os.X_OK):
        raise OutputWriteError(f"cannot write in {str(place)!r}: it is read-only (permissions or a read-only "
                               "file system); choose a folder you can write to. Nothing was written.", 2)


def _is_within(inner: Path, outer: Path) -> bool:
    return inner == outer or outer in inner.parents


def _check_inputs(path: Path, inputs: Iterable[str | os.PathLike], flag: str, folder: bool) -> None:
    target = path.resolve()
    for item in inputs:
        if item is None:
            continue
        source = Path(item).resolve()
        if (folder and _is_within(source, target)) or source == target:
            raise OutputConflictError(
                f"{_flagged(flag, path)} would replace the input {str(item)!r}; write the output elsewhere "
                "(even --force does not replace an input)")
    if folder and _is_within(Path.cwd().resolve(), target):
        raise OutputConflictError(
            f"{_flagged(flag, path)} is the current folder or holds it; give a folder inside it, e.g. "
            f"{flag or '--out'} {os.path.join(str(path), 'out')!r} (even --force does not replace the folder "
            "you are working in)")


def _something_there(path: Path, inputs, flag: str, *, replaced_whole: bool) -> bool:
    """The checks every output starts with: a writable place; whether something is at ``path``, not an input.

    Raises:
        OutputWriteError: the place is read-only.
        OutputConflictError: ``path`` is (or, ``replaced_whole``, holds) an input or the working folder.
    """
    _check_writable(Path(os.path.abspath(path)))
    if not (path.exists() or path.is_symlink()):
        return False
    _check_inputs(path, inputs, flag, folder=replaced_whole)
    return True


def check_output_folder(path: str | os.PathLike, kind: str, *, force: bool = False, flag: str = "--out",
                        inputs: Iterable[str | os.PathLike] = (), recognise: Recogniser | None = None) -> Path:
    """Check that a folder output of ``kind`` may be written at ``path`` (see the module docstring).

    Args:
        path: the folder the output replaces.
        kind: what the output is (``"avatar"``, ``"detection"``, ...), as written in its marker.
        force: replace whatever is there (inputs and the working folder excepted).
        flag: the option that named the path, quoted in errors.
        inputs: the run's input files; a folder holding one is never replaced.
        recognise: tells fiton's earlier output of this kind written before markers existed.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputConflictError: the policy does not let the output replace what is there.
    """
    path = Path(path)
    if not _something_there(path, inputs, flag, replaced_whole=True) or force:
        return path
    if not path.is_dir():
        raise OutputConflictError(
            f"{_flagged(flag, path)} is a file, and this writes a folder ({kind}) there; nothing was touched. "
            "Give a new or empty folder, or add --force to replace the file")
    if not any(path.iterdir()):
        return path
    found = folder_kind(path) or (recognise(path) if recognise else None)
    if found == kind:
        foreign = _not_written_by_fiton(path)
        if foreign:
            shown = ", ".join(foreign[:_QUOTED_ENTRIES]) + (f", … ({len(foreign)} files)"
                                                             if len(foreign) > _QUOTED_ENTRIES else "")
            raise OutputConflictError(
                f"{_flagged(flag, path)} holds fiton's {kind} and files fiton did not write there ({shown}); "
                "nothing was touched. Move them out, give another folder, or add --force to replace it all")
        return path
    if found is not None:
        raise OutputConflictError(
            f"{_flagged(flag, path)} holds fiton's {found}, not a {kind}; nothing was touched. Give another "
            f"folder, or add --force to replace the {found}")
    raise OutputConflictError(
        f"{_flagged(flag, path)} is a folder fiton did not write (it holds {_entries(path)}); nothing was "
        "touched. Give a new or empty folder, or add --force to replace it and everything in it")


def check_output_file(path: str | os.PathLike, kind: str, *, force: bool = False, flag: str = "--out",
                      inputs: Iterable[str | os.PathLike] = (), recognise: Recogniser | None = None) -> Path:
    """Check that a file output of ``kind`` may be written at ``path`` (see the module docstring).

    ``recognise(path)`` returns the kind of fiton output an existing file is,
    or None; without it only ``force`` replaces an existing file.

    Raises:
        OutputConflictError: the policy does not let the output replace what is there.
    """
    path = Path(path)
    if not _something_there(path, inputs, flag, replaced_whole=path.is_dir()) or force:
        return path
    if path.is_dir():
        what = "an empty folder" if not any(path.iterdir()) else f"a folder (it holds {_entries(path)})"
        raise OutputConflictError(
            f"{_flagged(flag, path)} is {what}, and this writes a file ({kind}) there; nothing was touched. "
            "Give a file path, or add --force to replace the folder")
    found = None
    if recognise is not None:
        try:
            found = recognise(path)
        except (OSError, ValueError):
            found = None
    if found == kind:
        return path
    owner = f"fiton's {found}, not a {kind}" if found else "a file fiton did not write"
    raise OutputConflictError(
        f"{_flagged(flag, path)} exists and is {owner}; nothing was touched. Give another path, or add "
        "--force to replace it")


def check_collection_folder(path: str | os.PathLike, *, force: bool = False, flag: str = "--out") -> Path:
    """Check that files may be added to the folder ``path`` (it is a folder, or nothing yet).

    With ``force`` an existing file there is replaced by the folder when it is made.

    Raises:
        OutputConflictError: ``path`` is a file.
    """
    path = Path(path)
    _check_writable(Path(os.path.abspath(path)) / "frame")  # files go inside it
    if (path.exists() or path.is_symlink()) and not path.is_dir() and not force:
        raise OutputConflictError(
            f"{_flagged(flag, path)} is a file, and this writes files into a folder there; nothing was "
            "touched. Give a folder path, or add --force to replace the file")
    return path


@contextlib.contextmanager
def staged_files(folder: str | os.PathLike) -> Iterator[Callable[[Path], Path]]:
    """Add files to ``folder`` all together, when the block succeeds; none when it fails.

    Yields ``stage(final) -> Path``: where to write the file that becomes
    ``final`` (a path in ``folder``), in a hidden staging folder inside it. When
    the block finishes, every staged file is renamed onto its final path (each
    rename atomic); when it fails or is interrupted the staging folder goes,
    and so does ``folder`` if this made it. Other files in ``folder`` are never
    touched. (:func:`check_collection_folder` and the file checks come first.)

    Raises:
        OutputWriteError: the folder cannot be written (permissions, space).
    """
    folder = Path(folder)
    made = not folder.is_dir()
    _make_folder(folder)
    try:
        staging = Path(tempfile.mkdtemp(prefix=".fiton-staging.", dir=folder))
    except OSError as exc:
        raise write_error(exc, folder, "write in", own_path=True) from exc
    planned: dict[Path, Path] = {}

    def stage(final: Path) -> Path:
        final = Path(final)
        if final.parent.resolve() != folder.resolve():
            raise ValueError(f"{final} is not a file of {folder}")
        planned[final] = staging / final.name
        return planned[final]

    try:
        yield stage
        for final, tmp in planned.items():
            if tmp.exists():
                try:
                    os.replace(tmp, final)
                except OSError as exc:
                    raise write_error(exc, final, own_path=True) from exc
    except BaseException:  # noqa: B036 - cleanup only: the exception is re-raised unchanged
        shutil.rmtree(staging, ignore_errors=True)
        if made:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only when nothing else is in it
        raise
    shutil.rmtree(staging, ignore_errors=True)


def _make_folder(path: Path) -> None:
    """Make ``path`` (a folder) and its parents; a file in the way is replaced (``force`` was checked)."""
    if (path.exists() or path.is_symlink()) and not path.is_dir():
        path.unlink()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(exc, path, "make the folder") from exc


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None, *, kind: str | None = None,
                force: bool = False, flag: str = "--out", inputs: Iterable[str | os.PathLike] = (),
                recognise: Recogniser | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    On any exception the temporary file is removed and ``path`` is left as it was,
    so an interrupted run never leaves a partial file. ``suffix`` (default: the
    target's) lets writers that pick a format by extension work on the temp file.

    With ``kind`` the output policy is checked first (:func:`check_output_file`,
    with ``force``, ``flag``, ``inputs`` and ``recognise``). Without it nothing is
    checked: for files inside a folder that is itself being written atomically.

    Raises:
        OutputConflictError: the policy refuses ``path``.
        OutputWriteError: the file cannot be written there (permissions, space).
    """
    path = Path(path)
    if kind is not None:
        check_output_file(path, kind, force=force, flag=flag, inputs=inputs, recognise=recognise)
    if path.is_symlink():  # a link to a file: the file is what is replaced, as cp does
        path = Path(os.path.realpath(path))
    _make_folder(path.parent)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix or ".tmp",
                                   dir=path.parent)
    except OSError as exc:
        raise write_error(exc, path.parent, "write in", own_path=True) from exc
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp makes the file private (0600); give it the mode a plain open() would:
    # the replaced file's mode, else 0666 less the umask.
    try:
        mode = path.stat().st_mode & 0o7777 if path.is_file() else 0o666 & ~_umask()
    except OSError:
        mode = 0o666 & ~_umask()
    os.chmod(tmp_path, mode)
    try:
        try:
            yield tmp_path
        except OSError as exc:
            raise write_error(exc, path) from exc
        if path.is_dir() and not path.is_symlink():  # --force onto a folder: it goes, the file comes
            shutil.rmtree(path)
        try:
            os.replace(tmp_path, path)
        except OSError as exc:
            raise write_error(exc, path, own_path=True) from exc
    except BaseException:  # noqa: B036 - cleanup only: the exception is re-raised unchanged
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes, **policy) -> None:
    """Write ``data`` to ``path`` atomically (``policy``: the keywords of :func:`atomic_path`)."""
    with atomic_path(path, **policy) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike, text: str, **policy) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically (``policy``: the keywords of :func:`atomic_path`)."""
    atomic_write_bytes(path, text.encode("utf-8"), **policy)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, *, kind: str, force: bool = False, flag: str = "--out",
                     inputs: Iterable[str | os.PathLike] = (),
                     recognise: Recogniser | None = None) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path``.

    The output policy is checked first (:func:`check_output_folder`). Files are
    written into the temporary folder, then fiton's :data:`MARKER` of ``kind``
    listing them with their SHA-256 (what :func:`check_output_folder` compares);
    only when the block finishes is it renamed onto ``path`` (what was there is
    moved aside first and removed after), so readers see the old folder or the
    new one, never a mix, and a failed run leaves ``path`` as it was.

    Raises:
        OutputConflictError: the policy refuses ``path``.
        OutputWriteError: the folder cannot be written there (permissions, space).
    """
    path = Path(path)
    check_output_folder(path, kind, force=force, flag=flag, inputs=inputs, recognise=recognise)
    # the real path: renaming "." or "a/.." fails (EBUSY, EINVAL), and a link to a folder means the folder
    target = Path(os.path.realpath(path))
    _make_folder(target.parent)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    except OSError as exc:
        raise write_error(exc, target.parent, "write in", own_path=True) from exc
    try:
        try:
            yield tmp
            # the marker lists what fiton wrote, so a rerun can tell files added or changed since
            record = {"tool": "fiton-usd", "kind": kind, "version": __version__, "files": _contents(tmp)}
            (tmp / MARKER).write_text(json.dumps(record, indent=1, sort_keys=True) + "\n", encoding="utf-8")
            os.chmod(tmp, 0o777 & ~_umask())
            if target.exists() or target.is_symlink():
                old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
                old.rmdir()
                os.replace(target, old)
                os.replace(tmp, target)
                _remove(old)
            else:
                os.replace(tmp, target)
        except OSError as exc:
            raise write_error(exc, path) from exc
    except BaseException:  # noqa: B036 - cleanup only: the exception is re-raised unchanged
        shutil.rmtree(tmp, ignore_errors=True)
        raise
