"""Files written whole or not at all, and output paths checked before any work.

The plain files the package writes (results, figures, reports, replays, episodes,
tables, the kernel and value-table caches) go through :func:`atomic_path` (a Zarr
store has its own protocol, :mod:`aacas.sweeps.store`): the writer fills a hidden sibling in the
same folder (``.NAME.writing-PID-TOKEN.SUFFIX``: the suffix kept, so a writer that
picks its format by the suffix still does), which is then renamed onto the target
with :func:`os.replace`. A reader therefore sees the old file or the new one, never a
part; on any failure, Ctrl-C included, the temporary file is removed and the old
file is left as it was. The temporary file is created by the writer as any file is
(``0o666`` less the umask: ``0o644`` under the usual umask), not with ``mkstemp``'s
private ``0o600``.

The checks (:func:`check_output`, :func:`check_output_file`,
:func:`check_output_folder`) fail before a command computes anything where its output
cannot be written, with one line naming the option, the path and why.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

from aacas.core.errors import ConfigError


def temp_sibling(path: Path) -> Path:
    """A hidden, unused name beside ``path`` that keeps its suffix."""
    token = f"{os.getpid()}-{os.urandom(4).hex()}"
    return path.with_name(f".{path.name}.writing-{token}{path.suffix}")


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` whole.

    The temporary file is removed whatever goes wrong (an exception, Ctrl-C), and
    ``path`` is then left as it was. ``OSError`` propagates as it is (see
    :func:`write_file` for one that names the path).

    Args:
        path: the file to write (its folder must exist).
    """
    target = Path(path)
    tmp = temp_sibling(target)
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def write_error(path: Path, exc: OSError, option: str | None = None) -> ConfigError:
    """One line for a failed write: the option and path, and the system's reason."""
    where = f"{option} {path}" if option else str(path)
    return ConfigError(f"{where}: cannot write it: {exc.strerror or exc}")


def write_file(
    path: str | os.PathLike[str], write: Callable[[Path], object], option: str | None = None
) -> Path:
    """Write ``path`` whole or not at all: ``write(tmp)`` fills a sibling that is renamed.

    Args:
        path: the file to write.
        write: writes the file at the path it is given.
        option: the command-line option that named ``path`` (for the error line).

    Returns:
        ``path``.

    Raises:
        ConfigError: the file cannot be written (no permission, no space left, a file
            size limit, ...): one line naming ``option``, the path and the reason.
    """
    target = Path(path)
    try:
        with atomic_path(target) as tmp:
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


def check_output(path: Path, option: str = "--out") -> None:
    """Fail before any work if the folder ``path`` goes into is missing or not writable.

    Raises:
        ConfigError: the folder does not exist, is a file, or cannot be written in.
    """
    parent = path.parent
    if not parent.is_dir():
        what = "not a folder" if parent.exists() else "no such folder"
        raise ConfigError(f"{option} {path}: {what}: {parent}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path}: cannot write in {parent} (permission denied)")


def check_output_file(path: Path, option: str = "--out") -> None:
    """Fail before any work if the file ``path`` cannot be written (:func:`check_output`).

    Raises:
        ConfigError: as :func:`check_output`, or ``path`` is a folder, or a file that
            cannot be overwritten.
    """
    check_output(path, option)
    if path.is_dir():
        raise ConfigError(f"{option} {path}: a folder, not a file")
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f"{option} {path}: cannot overwrite it (permission denied)")


def check_output_folder(path: Path, option: str = "--out") -> None:
    """Fail before any work if the output folder ``path`` cannot be made or written in.

    Raises:
        ConfigError: as :func:`check_output`, or a file is in the way of the folder,
            or the folder exists and cannot be written in.
    """
    check_output(path, option)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {path}: a file, not a folder")
    if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path}: cannot write in it (permission denied)")


__all__ = [
    "atomic_open",
    "atomic_path",
    "check_output",
    "check_output_file",
    "check_output_folder",
    "temp_sibling",
    "write_bytes",
    "write_error",
    "write_file",
    "write_text",
]
