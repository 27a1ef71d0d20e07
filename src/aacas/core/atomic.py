"""Outputs written whole or not at all, and output paths checked before any work.

Every file the package writes (results, figures, reports, replays, episodes, tables,
the kernel and value-table caches) goes through :func:`atomic_path` (a Zarr store has
its own protocol, :mod:`aacas.sweeps.store`): the writer fills a hidden sibling in the
same folder (``.NAME.writing-PID-TOKEN.SUFFIX``: the suffix kept, so a writer that
picks its format by the suffix still does), which is flushed to disk (``fsync``) and
then renamed onto the target with :func:`os.replace`. A reader therefore sees the old
file or the new one, never a part; on any failure, Ctrl-C included, the temporary
file is removed and the old file is left as it was. The temporary file is created by
the writer as any file is (``0o666`` less the umask: ``0o644`` under the usual umask),
not with ``mkstemp``'s private ``0o600``.

An output folder (an episode, a replay, a falsification, a study, ``reproduce``'s
results) is built by :func:`atomic_folder` in a hidden folder beside it (inside it,
where it exists already) and moved into place only once every file is written: on
failure nothing is left, not even the folders made for it.

The checks (:func:`check_output`, :func:`check_output_file`,
:func:`check_output_folder`) fail before a command computes anything where its output
cannot be written, with one line naming the option, the path and why.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

from aacas.core.errors import AacasError, ConfigError

#: The kernel's own (virtual) files: never an output's place. (A device, /dev/null
#: say, is refused as not a plain file: the rename would replace it.)
SYSTEM_FOLDERS = ("/proc", "/sys")


def temp_sibling(path: Path) -> Path:
    """A hidden, unused name beside ``path`` that keeps its suffix."""
    token = f"{os.getpid()}-{os.urandom(4).hex()}"
    return path.with_name(f".{path.name}.writing-{token}{path.suffix}")


def flush_to_disk(path: Path) -> None:
    """``fsync`` the written file ``path``, so that the rename never shows an empty one."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _make_parents(folder: Path) -> list[Path]:
    """Make ``folder`` and its missing parents; return those made, the deepest first."""
    missing: list[Path] = []
    for p in (folder, *folder.parents):
        if p.exists():
            break
        missing.append(p)
    for p in reversed(missing):
        p.mkdir()
    return missing


def _remove_folders(made: list[Path]) -> None:
    for p in made:  # the deepest first; a folder something else wrote in stays
        with contextlib.suppress(OSError):
            p.rmdir()


@contextmanager
def atomic_path(path: str | os.PathLike[str], *, parents: bool = False) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` whole.

    The temporary file is flushed to disk and renamed onto ``path``; it is removed
    whatever goes wrong (an exception, Ctrl-C), and ``path`` is then left as it was.
    ``OSError`` propagates as it is (see :func:`write_file` for one that names the path).

    Args:
        path: the file to write.
        parents: make its missing folders (removed again on failure); else its
            folder must exist.
    """
    target = Path(path)
    tmp = temp_sibling(target)
    made: list[Path] = []
    done = False
    try:
        if parents:
            made = _make_parents(target.parent)
        yield tmp
        flush_to_disk(tmp)
        os.replace(tmp, target)
        done = True
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if not done:
            _remove_folders(made)


def _reason(exc: OSError) -> str:
    """The system's reason for ``exc``, with what it means where that is not plain."""
    text = exc.strerror or str(exc)
    if exc.errno == errno.EFBIG:
        return f"{text} (the file size limit, ulimit -f, is exceeded)"
    if exc.errno == errno.EROFS:
        return f"{text} (the file system is mounted read-only)"
    return text


def write_error(path: Path, exc: OSError, option: str | None = None) -> ConfigError:
    """One line for a failed write: the option and path, and the system's reason."""
    where = f"{option} {path}" if option else str(path)
    return ConfigError(f"{where}: cannot write it: {_reason(exc)}")


def write_file(
    path: str | os.PathLike[str],
    write: Callable[[Path], object],
    option: str | None = None,
    *,
    parents: bool = False,
) -> Path:
    """Write ``path`` whole or not at all: ``write(tmp)`` fills a sibling that is renamed.

    Args:
        path: the file to write.
        write: writes the file at the path it is given.
        option: the command-line option that named ``path`` (for the error line).
        parents: make the file's missing folders (:func:`atomic_path`).

    Returns:
        ``path``.

    Raises:
        ConfigError: the file cannot be written (no permission, no space left, a file
            size limit, ...): one line naming ``option``, the path and the reason.
    """
    target = Path(path)
    try:
        with atomic_path(target, parents=parents) as tmp:
            write(tmp)
    except OSError as exc:
        raise write_error(target, exc, option) from None
    return target


@contextmanager
def atomic_open(
    path: str | os.PathLike[str],
    option: str | None = None,
    *,
    encoding: str | None = None,
    newline: str | None = None,
) -> Iterator[TextIO]:
    """A text file to write, put in place whole when the block ends (:func:`atomic_path`).

    ``encoding`` and ``newline`` are :func:`open`'s (``newline=""``: written as is,
    as the :mod:`csv` module wants).

    Raises:
        ConfigError: the file cannot be written (as :func:`write_file`).
    """
    target = Path(path)
    try:
        with atomic_path(target) as tmp, open(tmp, "w", encoding=encoding, newline=newline) as fh:
            yield fh
    except OSError as exc:
        raise write_error(target, exc, option) from None


def write_text(
    path: str | os.PathLike[str],
    text: str,
    option: str | None = None,
    *,
    encoding: str | None = None,
) -> Path:
    """Write ``text`` to ``path`` whole or not at all (as :meth:`Path.write_text` writes it)."""
    with atomic_open(path, option, encoding=encoding) as fh:
        fh.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike[str], data: bytes, option: str | None = None) -> Path:
    """Write ``data`` to ``path`` whole or not at all (:func:`write_file`)."""
    return write_file(path, lambda tmp: tmp.write_bytes(data), option)


def write_netcdf(
    path: str | os.PathLike[str], ds: Any, option: str | None = None, *, parents: bool = False
) -> Path:
    """Write the Dataset ``ds`` to ``path`` as netCDF (h5netcdf), whole or not at all.

    The file is made in memory and then written (:func:`write_file`): HDF5 writing
    to a file that fails midway (no space left, a file size limit) can crash the
    process, where a failed plain write is one line.
    """
    data = ds.to_netcdf(engine="h5netcdf")
    return write_file(path, lambda tmp: tmp.write_bytes(data), option, parents=parents)


@contextmanager
def atomic_folder(path: str | os.PathLike[str], option: str | None = None) -> Iterator[Path]:
    """Yield a hidden folder to write an output folder's files in; on success they move in.

    The folder ``path`` is checked first (:func:`check_output_folder`). Where it does
    not exist, it is built as a hidden sibling (its missing parents made) and renamed
    into place; where it does, the files are written in a hidden folder inside it and
    then moved over the old ones. On any failure the hidden folder is removed, and so
    are the parents made for it: nothing is left, and an old output stays as it was.
    An error names the files by their place in ``path``, not in the hidden folder.

    Raises:
        ConfigError: the folder cannot be made or written (as :func:`write_file`).
    """
    target = Path(path)
    check_output_folder(target, option)
    exists = target.is_dir()
    try:
        made = [] if exists else _make_parents(target.parent)
    except OSError as exc:
        raise write_error(target, exc, option) from None
    stage = (
        target / f".writing-{os.getpid()}-{os.urandom(4).hex()}" if exists else temp_sibling(target)
    )
    done = False
    try:
        try:
            stage.mkdir()
            yield stage
            _move_in(stage, target, exists)
            done = True
        except OSError as exc:
            shown = Path(_shown(str(exc.filename or target), stage, target))
            raise write_error(shown, exc, option) from None
        except AacasError as exc:
            if str(stage) not in str(exc):
                raise
            try:
                renamed = type(exc)(_shown(str(exc), stage, target))
            except Exception:  # noqa: BLE001 - an error class made otherwise: as it is
                raise exc from None
            raise renamed from None
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)
        if not done:
            _remove_folders(made)


def placed(paths: list[Path], stage: Path, target: Path) -> list[Path]:
    """The paths of files written under ``stage`` once :func:`atomic_folder` moved them."""
    return [target / p.relative_to(stage) for p in paths]


def _shown(text: str, stage: Path, target: Path) -> str:
    return text.replace(str(stage), str(target))


def _move_in(stage: Path, target: Path, exists: bool) -> None:
    """Put the files built in ``stage`` in place under ``target`` (see :func:`atomic_folder`)."""
    if not exists:
        os.rename(stage, target)
        return
    for src in sorted(stage.rglob("*")):
        dest = target / src.relative_to(stage)
        if src.is_dir():
            dest.mkdir(exist_ok=True)
        else:
            os.replace(src, dest)


def _where(path: Path, option: str | None) -> str:
    return f"{option} {path}" if option else str(path)


def _check_place(path: Path, option: str | None, parents: bool) -> None:
    """The checks every output shares: not a system folder; its folder can be written in."""
    where = _where(path, option)
    full = Path(os.path.abspath(path))
    real = full.resolve()
    for top in SYSTEM_FOLDERS:
        for p in (full, real):
            if p == Path(top) or Path(top) in p.parents:
                raise ConfigError(f"{where}: under {top}, a system folder: not a place for outputs")
    parent = path.parent  # as given (relative: named so), "." and "/" exist
    existing = next(p for p in (parent, *parent.parents) if p.exists() or p.is_symlink())
    if not existing.is_dir():
        raise ConfigError(f"{where}: {existing} is a file, not a folder")
    if existing != parent and not parents:
        raise ConfigError(f"{where}: no such folder: {parent}")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ConfigError(f"{where}: cannot write in {existing} (permission denied)")


def check_output(path: Path, option: str | None = "--out") -> None:
    """Fail before any work if the folder ``path`` goes into is missing or not writable.

    Raises:
        ConfigError: the folder does not exist, is a file, or cannot be written in, or
            ``path`` is under /proc or /sys.
    """
    _check_place(Path(path), option, parents=False)


def check_output_file(path: Path, option: str | None = "--out", *, parents: bool = False) -> None:
    """Fail before any work if the file ``path`` cannot be written (:func:`check_output`).

    Args:
        path: the file.
        option: the option that named it (for the message).
        parents: its missing folders will be made (then only the nearest folder that
            exists must be writable).

    Raises:
        ConfigError: as :func:`check_output`, or ``path`` is a folder, or not a plain
            file, or a file that cannot be overwritten.
    """
    path = Path(path)
    _check_place(path, option, parents)
    where = _where(path, option)
    if path.is_dir():
        raise ConfigError(f"{where}: a folder, not a file")
    if path.exists() and not path.is_file():
        raise ConfigError(f"{where}: not a plain file")
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f"{where}: cannot overwrite it (permission denied)")


def check_output_folder(path: Path, option: str | None = "--out") -> None:
    """Fail before any work if the output folder ``path`` cannot be made or written in.

    Its missing parents may be made: the nearest folder that exists must be writable.

    Raises:
        ConfigError: as :func:`check_output`, or a file is in the way of the folder,
            or the folder exists and cannot be written in.
    """
    path = Path(path)
    _check_place(path, option, parents=True)
    where = _where(path, option)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{where}: a file, not a folder")
    if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        raise ConfigError(f"{where}: cannot write in it (permission denied)")


__all__ = [
    "SYSTEM_FOLDERS",
    "atomic_folder",
    "atomic_open",
    "atomic_path",
    "check_output",
    "check_output_file",
    "check_output_folder",
    "flush_to_disk",
    "placed",
    "temp_sibling",
    "write_bytes",
    "write_error",
    "write_file",
    "write_netcdf",
    "write_text",
]
