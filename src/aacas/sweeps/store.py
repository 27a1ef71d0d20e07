"""Sweeps streamed to a Zarr store, tile by tile, resumable, verifiable.

Layout of a store (a Zarr v3 group, read with plain ``xarray.open_zarr``):

- the result variables of :func:`aacas.run_sweep` (``outcome``, ``collided``,
  ``steps``, ``end_time``, ``collision_time``, ``min_separation``) over the sweep's
  dims, chunked so that one tile is one chunk of each (every chunk is written, even
  one that equals the fill value, so a finished tile has every chunk file);
- the coordinates (grid axes; sampled values along ``sample``);
- ``tile_done`` (dim ``tile``): 1 once a tile's data are written, 0 before;
- ``tile_sha256`` (dims ``tile``, ``tile_variable``, ``sha256``): the SHA-256 of each
  of a finished tile's chunk files, in the order of :data:`TILE_VARIABLES`;
- attributes: the sweep config (JSON), the tiling, the engine that computed it, the
  engine(s) each group of cells runs on (``engine``, ``engine_reason``), the package
  version;
- ``aacas.json``: the store's identity (config, tiling, engine), the SHA-256 of
  every metadata file and of every coordinate's chunk files, and that of a
  ``tile_done`` chunk holding 1, written once at creation;
- ``.aacas.lock``: an empty file that a writing process holds a lock on.

The empty store is built in a hidden sibling folder and renamed into place, so a
store either exists whole or not at all. A tile's chunks are written first (Zarr
writes each chunk file atomically), then its checksums, then its ``tile_done``
flag. A sweep killed at any point therefore leaves every flagged tile complete;
running the same command again computes only the unflagged tiles (and flagged ones
whose chunk files are missing, or whose flag is damaged) and rewrites them whole,
so the finished store is the same, bit for bit, as an uninterrupted run's. A store
remembers its config and its engine: resuming with another one is refused.
:meth:`SweepStore.verify` checks every finished tile against its checksums;
:meth:`SweepStore.check` (run before every read,
:meth:`aacas.sweeps.results.Result.dataset`) checks the metadata, coordinates, flags
and finished tiles and refuses a damaged store in one error;
:meth:`SweepStore.repair` rebuilds damaged metadata and coordinates and recomputes
the damaged tiles.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import shutil
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import xarray as xr

from aacas.components.base import unimportable_component
from aacas.core.errors import AacasError, ConfigError
from aacas.core.schema import RESULT_VARIABLES, VARIABLES, Outcome, result_variables
from aacas.sweeps.executors import Executor, InProcess
from aacas.sweeps.sweep import (
    VARIABLE_ATTRS,
    SweepConfig,
    empty_dataset,
    engine_attrs,
    engine_parts,
)
from aacas.sweeps.tiles import DEFAULT_TILE_SIZE, Tiling, tile_shape

FILL: dict[str, Any] = {k: v.fill for k, v in VARIABLES.items() if not v.per_agent}
DTYPES: dict[str, Any] = {**RESULT_VARIABLES, "collided": np.bool_}
ATTRS: dict[str, dict[str, Any]] = {
    **VARIABLE_ATTRS,
    "outcome": {
        **VARIABLE_ATTRS["outcome"],
        "long_name": "how the episode ended (-1: not computed yet)",
    },
}
#: The arrays with one chunk per tile, in the order of ``tile_sha256``'s rows.
TILE_VARIABLES: tuple[str, ...] = tuple(DTYPES)
#: Store format: 1 had no checksums, manifest, lock or engine; 2 has them.
STORE_FORMAT = 2
MANIFEST = "aacas.json"
LOCK = ".aacas.lock"


@dataclass(frozen=True)
class StoredArray:
    """One per-tile array of a store: dtype, fill value before it is computed, attributes.

    ``extra`` names trailing dims beyond the sweep's, with their lengths (a tile's chunk
    spans them whole).
    """

    dtype: Any
    fill: Any
    attrs: dict[str, Any]
    extra: tuple[tuple[str, int], ...] = ()


_PARTIAL = re.compile(r"\.[0-9a-f]{32}\.partial$")  # Zarr's temporary files
_CREATING = ".creating-"


class StoreError(AacasError):
    """A store cannot be written, read or locked; the message names the store."""


def _write_failure(path: Path, exc: OSError) -> StoreError:
    """One line for a failed write: disk full, file too large, no permission, ..."""
    reason = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", -1)):
        hint = "; make room (or raise the file size limit) and run the same command to resume"
    else:
        hint = ""
    where = f" ({exc.filename})" if exc.filename else ""
    return StoreError(f"cannot write {path}: {reason}{where}{hint}")


def _sha256(path: Path) -> bytes:
    return hashlib.sha256(path.read_bytes()).digest()


def _metadata_files(root: Path) -> list[Path]:
    return sorted(root.rglob("zarr.json"))


def _coordinate_files(root: Path) -> list[Path]:
    """The chunk files of a just-built store: its coordinates' (no tile is written yet)."""
    files = (f for f in root.rglob("*") if f.is_file())
    return sorted(f for f in files if f.relative_to(root).parts[1:2] == ("c",))


def resolve_store_engine(config: SweepConfig, engine: str) -> str:
    """The engine (``numpy`` or ``numba``) that ``engine`` runs the sweep's base scenario with.

    Raises:
        ConfigError: for an unknown engine, or numba where it cannot run.
    """
    from aacas.engines.game import resolve_engine
    from aacas.scenario.build import build_setup

    return resolve_engine(engine, build_setup(config.scenario))


# ---- locking ------------------------------------------------------------------------------


def _lock_holder(fd: int) -> int | None:
    """Pid of the process holding a lock on ``fd``'s file (Linux: /proc/locks)."""
    st = os.fstat(fd)
    dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        parts = line.split()
        # "1: FLOCK  ADVISORY  WRITE 1234 00:2e:5678 0 EOF" ("->" marks a waiter)
        if "->" not in parts and len(parts) >= 6 and parts[5] == dev:
            with contextlib.suppress(ValueError):
                return int(parts[4])
    return None


#: Lock file descriptors this process holds (closed in forked children, see below).
_HELD_LOCKS: set[int] = set()


def _close_inherited_locks() -> None:
    # A forked child gets copies of the parent's descriptors, and with them a share in
    # its locks: closing the copies leaves the lock to the parent alone, so that it
    # ends with the parent even if a child lives on.
    for fd in list(_HELD_LOCKS):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD_LOCKS.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_inherited_locks)


def _try_lock(path: Path) -> tuple[int | None, int | None]:
    """Lock ``path`` (created if missing) exclusively without waiting.

    Returns ``(fd, None)`` with the lock held, or ``(None, pid)`` if another process
    holds it (``pid`` where known). The lock (``flock``) ends when the process ends,
    however it ends; forked children do not keep it.
    """
    import fcntl

    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno not in (errno.EACCES, errno.EAGAIN, errno.EWOULDBLOCK):
            os.close(fd)
            raise
        holder = _lock_holder(fd)
        os.close(fd)
        return None, holder
    _HELD_LOCKS.add(fd)
    return fd, None


def _unlock(fd: int) -> None:
    _HELD_LOCKS.discard(fd)
    os.close(fd)


def _pid_alive(pid: str) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:
        return True
    return True


# ---- the store ----------------------------------------------------------------------------


@dataclass
class SweepStore:
    """A sweep's Zarr store on disk.

    Subclasses store other per-cell results the same way: they override
    :attr:`config_class`, :meth:`arrays`, :meth:`template`, :meth:`tile_values` and
    :meth:`run`.
    """

    path: Path
    config: SweepConfig
    tiling: Tiling
    engine: str | None = None  # the engine that computes it (None: format 1, unknown)
    format: int = STORE_FORMAT
    _lock_fd: int | None = field(default=None, repr=False, compare=False)
    #: The config model a store of this class holds.
    config_class: ClassVar[type[SweepConfig]] = SweepConfig

    def arrays(self) -> dict[str, StoredArray]:
        """The per-tile arrays, in the order of ``tile_sha256``'s rows.

        The DAA metrics, then the safety filter's results, come last, and only for a
        sweep that computes them (a store made before they existed has none).
        """
        extra = result_variables(self.config.metrics, self.config.filtered)
        dtypes = {**DTYPES, **{k: v for k, v in extra.items() if k not in DTYPES}}
        return {name: StoredArray(dt, FILL[name], ATTRS[name]) for name, dt in dtypes.items()}

    @property
    def tile_variables(self) -> tuple[str, ...]:
        """Names of the per-tile arrays (:meth:`arrays`), in order."""
        return tuple(self.arrays())

    def template(self) -> xr.Dataset:
        """The coordinates and attributes of the empty store.

        The attributes say which engine(s) will compute it, group by group, as a ``.nc``
        result's do (``engine``, e.g. ``numba+numpy``, and ``engine_reason``); the
        identity's ``aacas_engine`` stays the base scenario's engine, which resuming checks.
        """
        ds = empty_dataset(self.config)
        if self.engine is not None:
            # ``numba`` resolves like ``auto`` group by group (a group numba cannot run
            # would have been refused); ``numpy`` runs every group on numpy.
            requested = "numpy" if self.engine == "numpy" else "auto"
            choices = [c for _, c in engine_parts(self.config, requested)]
            ds.attrs.update(engine_attrs(choices))
        return ds

    def tile_values(self, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every per-tile array's block from a computed tile's values (adds ``collided``)."""
        return {**values, "collided": values["outcome"] == int(Outcome.COLLISION)}

    # ---- opening -----------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | Path) -> SweepStore:
        """Open an existing store (raises :class:`ConfigError` if it is not one)."""
        p = Path(path)
        return cls.from_identity(p, cls.identity(p))

    @classmethod
    def identity(cls, path: str | Path) -> dict[str, Any]:
        """The store's identity as written: its ``config`` (JSON text), tiling, engine, format.

        Read from the manifest, or from the root attributes where there is none (format 1).

        Raises:
            ConfigError: ``path`` is missing or not a store.
        """
        p = Path(path)
        if not p.exists():
            raise ConfigError(f"no such store: {p}")
        if not p.is_dir():
            raise ConfigError(f"{p} is not an aacas sweep store (a file, not a folder)")
        manifest = p / MANIFEST
        try:
            attrs = json.loads(manifest.read_text()) if manifest.is_file() else cls._root_attrs(p)
            if not isinstance(attrs, dict):
                raise TypeError("not a table")
            str(attrs["config"])
        except (OSError, KeyError, ValueError, TypeError) as exc:
            if manifest.is_file():
                raise cls._damaged_manifest(p, exc.__class__.__name__) from None
            raise cls._not_a_store(p, exc) from None
        return attrs

    @staticmethod
    def _damaged_manifest(p: Path, why: str) -> ConfigError:
        return ConfigError(
            f"{p}: its {MANIFEST} is damaged ({why}), so the store cannot be read and cannot "
            "be repaired; run the sweep again to another --out"
        )

    @classmethod
    def from_identity(cls, path: str | Path, attrs: dict[str, Any]) -> SweepStore:
        """The store at ``path`` with the identity :meth:`identity` read.

        Raises:
            ConfigError: the identity is not a store's of this class, or its config
                names a component whose module cannot be imported now.
        """
        p = Path(path)
        try:
            config = cls.config_class.model_validate_json(str(attrs["config"]))
            shape: Any = attrs["aacas_shape"]
            block: Any = attrs["aacas_tile"]
            tiling = Tiling(tuple(int(n) for n in shape), tuple(int(n) for n in block))
            engine = attrs.get("aacas_engine")
            fmt = int(attrs.get("aacas_store_format", 1))
        except (OSError, KeyError, ValueError, TypeError) as exc:
            why = None
            with contextlib.suppress(KeyError, ValueError, TypeError):
                why = unimportable_component(json.loads(str(attrs["config"])))
            if why is not None:
                raise ConfigError(f"{p}: {why}") from None
            if (p / MANIFEST).is_file():
                raise cls._damaged_manifest(p, exc.__class__.__name__) from None
            raise cls._not_a_store(p, exc) from None
        if tiling.shape != config.shape or not all(
            1 <= b <= n for n, b in zip(tiling.shape, tiling.block, strict=False)
        ):
            why = f"tiles of {list(tiling.block)} over {list(tiling.shape)} for a sweep of "
            why += f"{list(config.shape)}"
            if (p / MANIFEST).is_file():
                raise cls._damaged_manifest(p, why)
            raise ConfigError(f"{p} is not an aacas sweep store ({why})")
        return cls(p, config, tiling, None if engine is None else str(engine), fmt)

    @staticmethod
    def _not_a_store(p: Path, exc: Exception) -> ConfigError:
        what = "no zarr.json" if not (p / "zarr.json").exists() else exc.__class__.__name__
        return ConfigError(f"{p} is not an aacas sweep store ({what})")

    @staticmethod
    def _root_attrs(p: Path) -> dict[str, Any]:
        import zarr

        try:
            return dict(zarr.open_group(str(p), mode="r").attrs)
        except Exception as exc:  # noqa: BLE001 - zarr's many "not a group" errors
            raise ValueError(str(exc)) from None

    @classmethod
    def create_or_resume(
        cls,
        path: str | Path,
        config: SweepConfig,
        tile_size: int = DEFAULT_TILE_SIZE,
        engine: str = "auto",
    ) -> SweepStore:
        """Open the store for ``config`` at ``path``, creating it if it does not exist.

        The returned store holds the store's lock until :meth:`close` (or the end of
        the process): no other process can write it meanwhile.

        Args:
            path: the store (a folder; its parent folder must exist).
            config: the sweep.
            tile_size: episodes per tile, for a new store.
            engine: ``auto``, ``numpy`` or ``numba``; what it resolves to is part of
                the store's identity.

        Raises:
            ConfigError: the store exists and was made for another config or engine,
                or ``path`` is not a place a store can be made.
            StoreError: another process is writing the store, or it cannot be written.
        """
        p = Path(path)
        resolved = resolve_store_engine(config, engine)
        parent = p.parent
        if not parent.is_dir():
            raise ConfigError(f"--out {p}: no such folder: {parent}")
        cls._remove_stale(p)
        if not p.exists() or (p.is_dir() and not any(p.iterdir())):
            tiling = Tiling(config.shape, tile_shape(config.shape, tile_size))
            store = cls(p, config, tiling, resolved)
            if store._create_atomic():
                return store
        if p.exists() and not p.is_dir():
            raise ConfigError(f"--out {p}: a file that is not an aacas sweep store")
        store = cls.open(p)
        store.lock()
        try:
            store._check_identity(config, resolved)
            store._remove_partials()
        except BaseException:
            store.close()
            raise
        return store

    def _check_identity(self, config: SweepConfig, engine: str) -> None:
        if self.config != config:
            raise ConfigError(
                f"{self.path} holds a sweep with a different config; use another --out, or "
                "the config the store was made with (its 'config' attribute)"
            )
        if self.engine is not None and self.engine != engine:
            raise ConfigError(
                f"{self.path} was computed with the {self.engine} engine, not {engine}; "
                f"resume it with --engine {self.engine}, or use another --out"
            )

    # ---- locking -----------------------------------------------------------------------
    def lock(self) -> None:
        """Hold the store's lock (until :meth:`close`); fail if another process holds it.

        Raises:
            StoreError: another process is writing the store.
        """
        if self._lock_fd is not None:
            return
        try:
            fd, holder = _try_lock(self.path / LOCK)
        except OSError as exc:
            raise _write_failure(self.path, exc) from None
        if fd is None:
            who = f" (pid {holder})" if holder else ""
            raise StoreError(
                f"{self.path} is being written by another process{who}; wait for it or "
                "use another --out"
            )
        self._lock_fd = fd

    def close(self) -> None:
        """Release the store's lock."""
        if self._lock_fd is not None:
            _unlock(self._lock_fd)
            self._lock_fd = None

    # ---- creating ----------------------------------------------------------------------
    @staticmethod
    def _temp_prefix(p: Path) -> str:
        return f".{p.name}{_CREATING}"

    @classmethod
    def _remove_stale(cls, p: Path) -> None:
        """Remove the temporary folders of creations that were killed part-way."""
        with contextlib.suppress(OSError):
            for tmp in p.parent.glob(cls._temp_prefix(p) + "*"):
                if not tmp.is_dir():
                    continue
                if (tmp / LOCK).exists():
                    fd, _ = _try_lock(tmp / LOCK)
                    if fd is None:
                        continue  # another process is creating it right now
                    shutil.rmtree(tmp, ignore_errors=True)
                    _unlock(fd)
                elif not _pid_alive(tmp.name.rsplit("-", 1)[-1]):
                    shutil.rmtree(tmp, ignore_errors=True)

    def _create_atomic(self) -> bool:
        """Build the empty store beside its place, locked, and rename it into place.

        Returns False if another process put a store there first.
        """
        p = self.path
        tmp = p.parent / f"{self._temp_prefix(p)}{os.getpid()}"
        try:
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            self._build(tmp)
            # Locked before it is in place: no other writer can take it in between.
            self._lock_fd, _ = _try_lock(tmp / LOCK)
        except OSError as exc:
            self.close()
            shutil.rmtree(tmp, ignore_errors=True)
            raise _write_failure(p, exc) from None
        except BaseException:
            self.close()
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        try:
            os.rename(tmp, p)  # replaces nothing but an empty folder
        except OSError as exc:
            self.close()
            shutil.rmtree(tmp, ignore_errors=True)
            if exc.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
                return False
            raise _write_failure(p, exc) from None
        return True

    def _identity(self) -> dict[str, Any]:
        return {
            "aacas_shape": list(self.tiling.shape),
            "aacas_tile": list(self.tiling.block),
            "aacas_engine": self.engine,
            "aacas_store_format": STORE_FORMAT,
        }

    def _build(self, root: Path) -> None:
        """Write the empty store (metadata and coordinates) under ``root``."""
        import zarr

        tmpl = self.template()
        tmpl.attrs.update(self._identity())
        with warnings.catch_warnings():
            # Zarr flags fixed-width string coordinates as not yet in its v3 spec.
            warnings.simplefilter("ignore", UserWarning)
            tmpl.to_zarr(str(root), mode="w-", consolidated=False, zarr_format=3)
            group = zarr.open_group(str(root), mode="r+")
            dims = list(self.config.dims)
            for name, spec in self.arrays().items():
                extra = tuple(n for _, n in spec.extra)
                group.create_array(
                    name,
                    shape=self.tiling.shape + extra,
                    chunks=self.tiling.block + extra,
                    dtype=spec.dtype,
                    fill_value=spec.fill,
                    dimension_names=dims + [d for d, _ in spec.extra],
                    attributes=spec.attrs,
                )
            flags: Any = group.create_array(
                "tile_done",
                shape=(self.tiling.count,),
                chunks=(1,),
                dtype=np.int8,
                fill_value=0,
                dimension_names=["tile"],
                attributes={"long_name": "1 once the tile's results are written"},
            )
            # A flag chunk holding 1, as :meth:`write` writes it: its checksum, then gone.
            with zarr.config.set({"array.write_empty_chunks": True}):
                flags[0] = 1
            done_chunk = root / "tile_done" / "c" / "0"
            done_sha256 = _sha256(done_chunk).hex()
            done_chunk.unlink()
            group.create_array(
                "tile_sha256",
                shape=(self.tiling.count, len(self.tile_variables), 32),
                chunks=(1, len(self.tile_variables), 32),
                dtype=np.uint8,
                fill_value=0,
                dimension_names=["tile", "tile_variable", "sha256"],
                attributes={
                    "long_name": "SHA-256 of each of the tile's chunk files",
                    "tile_variables": list(self.tile_variables),
                },
            )
            zarr.consolidate_metadata(str(root))
        manifest = {
            **self._identity(),
            "config": self.config.model_dump_json(),
            "metadata_sha256": {
                str(f.relative_to(root)): _sha256(f).hex() for f in _metadata_files(root)
            },
            "coordinate_sha256": {
                str(f.relative_to(root)): _sha256(f).hex() for f in _coordinate_files(root)
            },
            "tile_done_sha256": done_sha256,
        }
        (root / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")

    # ---- state ---------------------------------------------------------------------------
    def done(self) -> np.ndarray:
        """Boolean per tile: flagged as written (a damaged flag counts as not written)."""
        return self.flags()[0]

    def _flag_file(self, tile: int) -> Path:
        return self.path / "tile_done" / "c" / str(tile)

    def flags(self) -> tuple[np.ndarray, list[int]]:
        """Per tile, flagged as written; and the tiles whose flag is damaged.

        A flag is its chunk file of ``tile_done``: none (0), or the chunk that holds 1,
        whose checksum the manifest records; anything else is damaged. (A store made
        before that checksum was recorded has its flags decoded instead.)

        Raises:
            StoreError: the manifest or ``tile_done``'s metadata cannot be read.
        """
        want = self._manifest_data().get("tile_done_sha256") if self.format >= 2 else None
        count = self.tiling.count
        if isinstance(want, str):
            done = np.zeros(count, bool)
            bad = []
            for t in range(count):
                try:
                    data = self._flag_file(t).read_bytes()
                except FileNotFoundError:
                    continue
                except OSError:
                    bad.append(t)
                    continue
                if hashlib.sha256(data).hexdigest() == want:
                    done[t] = True
                else:
                    bad.append(t)
            return done, bad
        import zarr

        try:
            array = zarr.open_array(str(self.path / "tile_done"), mode="r")
        except Exception as exc:  # noqa: BLE001 - missing or damaged metadata
            raise StoreError(
                f"{self.path}: cannot read tile_done ({exc.__class__.__name__}); "
                f"check it with 'aacas verify {self.path}'"
            ) from None
        try:
            values = np.asarray(array[:]).astype(np.int64)
        except Exception:  # noqa: BLE001 - a damaged chunk: read them one by one
            values = np.full(count, -1, np.int64)
            for t in range(count):
                with contextlib.suppress(Exception):
                    values[t] = int(np.asarray(array[t]))
        bad = [int(t) for t in np.flatnonzero((values != 0) & (values != 1))]
        return values == 1, bad

    def chunk_files(self, tile: int) -> list[Path]:
        """The chunk files of tile ``tile``, one per :attr:`tile_variables` entry."""
        key = "/".join(str(int(i)) for i in np.unravel_index(tile, self.tiling.grid))
        return [
            self.path / name / "c" / (key + "/0" * len(spec.extra))
            for name, spec in self.arrays().items()
        ]

    def _checksum_file(self, tile: int) -> Path:
        return self.path / "tile_sha256" / "c" / str(tile) / "0" / "0"

    def _complete(self, tile: int) -> bool:
        """Cheap check: a flagged tile's files all exist (format 1 skipped empty chunks)."""
        if self.format < 2:
            return True
        files = [*self.chunk_files(tile), self._checksum_file(tile)]
        return all(f.is_file() for f in files)

    def missing(self) -> list[int]:
        """Tiles still to compute: not flagged, or flagged with chunk files missing."""
        done = self.done()
        return [t for t in range(self.tiling.count) if not (done[t] and self._complete(t))]

    def tile_cells(self, tile: int) -> int:
        """Cells in tile ``tile``."""
        return int(np.prod([s.stop - s.start for s in self.tiling.region(tile)]))

    def write(self, tile: int, values: dict[str, np.ndarray]) -> None:
        """Write a tile's results, then their checksums, then flag it done.

        Raises:
            StoreError: the disk is full, a file would be too large, or the like.
        """
        try:
            self._write(tile, values)
        except OSError as exc:
            raise _write_failure(self.path, exc) from None

    def _write(self, tile: int, values: dict[str, np.ndarray]) -> None:
        import zarr

        region = self.tiling.region(tile)
        with zarr.config.set({"array.write_empty_chunks": True}):
            group: Any = zarr.open_group(str(self.path), mode="r+")
            blocks = self.tile_values(values)
            for name in self.arrays():
                group[name][region] = blocks[name]
            if self.format >= 2:
                digests = [np.frombuffer(_sha256(f), np.uint8) for f in self.chunk_files(tile)]
                group["tile_sha256"][tile] = np.stack(digests)
            group["tile_done"][tile] = 1

    def dataset(self) -> xr.Dataset:
        """The store as an xarray Dataset (lazy)."""
        return xr.open_zarr(str(self.path))

    def _remove_partials(self) -> None:
        """Remove Zarr's temporary files left by a write that was killed part-way."""
        for f in self.path.rglob("*.partial"):
            if _PARTIAL.search(f.name):
                f.unlink(missing_ok=True)

    # ---- verifying -----------------------------------------------------------------------
    def _manifest_data(self) -> dict[str, Any]:
        try:
            data = json.loads((self.path / MANIFEST).read_text())
            if not isinstance(data, dict):
                raise TypeError("not a table")
            return data
        except (OSError, ValueError, TypeError):
            raise StoreError(
                f"{self.path}: its {MANIFEST} is missing or damaged, so it cannot be checked "
                "and cannot be repaired; run the sweep again to another --out"
            ) from None

    def _manifest(self, key: str = "metadata_sha256") -> dict[str, str]:
        """A table of checksums from the manifest (coordinates': empty for older stores)."""
        table = self._manifest_data().get(key, {} if key == "coordinate_sha256" else None)
        if not isinstance(table, dict):
            raise StoreError(
                f"{self.path}: its {MANIFEST} is missing or damaged, so it cannot be checked "
                "and cannot be repaired; run the sweep again to another --out"
            )
        return {str(k): str(v) for k, v in table.items()}

    def _changed_files(self, key: str) -> list[str]:
        if self.format < 2:
            raise StoreError(f"{self.path} has no checksums (made by an older aacas)")
        bad = []
        for rel, digest in sorted(self._manifest(key).items()):
            f = self.path / rel
            if not f.is_file():
                bad.append(f"{rel}: missing")
            elif _sha256(f).hex() != digest:
                bad.append(f"{rel}: changed")
        return bad

    def verify_metadata(self) -> list[str]:
        """Metadata files (``zarr.json``) that are missing or differ from creation."""
        return self._changed_files("metadata_sha256")

    def verify_coordinates(self) -> list[str]:
        """Coordinates' chunk files that are missing or differ from creation.

        Empty for a store made before their checksums were recorded.
        """
        return self._changed_files("coordinate_sha256")

    def check(self) -> None:
        """Refuse a damaged store, before it is read: one error naming what is damaged.

        Checks the metadata files, the coordinates' chunk files, the ``tile_done``
        flags and every finished tile's chunk files against the checksums the store
        records. A store made by an older aacas (format 1) records none and is not
        checked.

        Raises:
            StoreError: something is damaged; the message names it and
                ``aacas verify PATH --repair``.
        """
        if self.format < 2:
            return
        parts = []
        meta = self.verify_metadata()
        if meta:
            parts.append("metadata " + ", ".join(meta))
        coords = self.verify_coordinates()
        if coords:
            parts.append("coordinate " + ", ".join(coords))
        if not meta:  # the tiles' checksums are read through the metadata
            damaged = self.verify()
            if damaged:
                tiles = sorted(damaged)
                first = f"tile {tiles[0]}: {damaged[tiles[0]]}"
                if len(tiles) == 1:
                    parts.append(first)
                else:
                    shown = ", ".join(map(str, tiles[:10]))
                    more = f" and {len(tiles) - 10} more" if len(tiles) > 10 else ""
                    parts.append(f"tiles {shown}{more} ({first})")
        if parts:
            raise StoreError(
                f"{self.path} is damaged: {'; '.join(parts)}; repair it with "
                f"'aacas verify {self.path} --repair'"
            )

    def verify(self) -> dict[int, str]:
        """Check every flagged tile's chunk files against its checksums.

        Returns:
            The damaged tiles, each with what is wrong (empty if none).

        Raises:
            StoreError: the store has no checksums (made by an older aacas), or its
                ``tile_done`` flags cannot be read.
        """
        if self.format < 2:
            raise StoreError(f"{self.path} has no checksums (made by an older aacas)")
        import zarr

        done, bad_flags = self.flags()
        try:
            checksums = zarr.open_array(str(self.path / "tile_sha256"), mode="r")
        except Exception as exc:  # noqa: BLE001 - missing or damaged metadata
            raise StoreError(
                f"{self.path}: cannot read tile_sha256 ({exc.__class__.__name__})"
            ) from None
        try:
            every: np.ndarray | None = np.asarray(checksums[:])  # one read where it can
        except Exception:  # noqa: BLE001 - a damaged checksum chunk: tile by tile
            every = None
        damaged: dict[int, str] = {
            t: f"its tile_done flag ({self._flag_file(t).relative_to(self.path)}) is damaged"
            for t in bad_flags
        }
        for tile in np.flatnonzero(done):
            t = int(tile)
            problem = self._check_tile(t, checksums, None if every is None else every[t])
            if problem is not None:
                damaged[t] = problem
        return dict(sorted(damaged.items()))

    def _check_tile(self, tile: int, checksums: Any, digests: Any = None) -> str | None:
        if not self._checksum_file(tile).is_file():
            return "its checksums are missing"
        try:
            if digests is None:
                digests = np.asarray(checksums[tile])
        except Exception as exc:  # noqa: BLE001 - a damaged checksum chunk
            return f"its checksums cannot be read ({exc.__class__.__name__})"
        for name, f, want in zip(self.tile_variables, self.chunk_files(tile), digests, strict=True):
            rel = f.relative_to(self.path)
            if not f.is_file():
                return f"{rel} ({name}) is missing"
            if _sha256(f) != bytes(want):
                return f"{rel} ({name}) does not match its checksum"
        return None

    def repair(
        self,
        executor: Executor | None = None,
        progress: Callable[[int], None] | None = None,
    ) -> tuple[list[str], list[str], dict[int, str]]:
        """Rebuild damaged metadata and coordinates, recompute damaged tiles; hold the lock.

        A tile with a damaged chunk file, checksum record or ``tile_done`` flag is
        recomputed whole; the repaired store is the same, file for file, as a clean run's.

        Returns:
            The rebuilt metadata files, the rebuilt coordinate chunk files and the
            recomputed tiles (each with what was wrong).

        Raises:
            StoreError: another process writes the store, or damaged metadata cannot
                be rebuilt the way it was made (another aacas version).
        """
        self.lock()
        bad_meta = self.verify_metadata()
        if bad_meta:
            self._rebuild_metadata([m.split(":", 1)[0] for m in bad_meta])
        bad_coords = self.verify_coordinates()
        if bad_coords:
            self._rebuild_metadata([m.split(":", 1)[0] for m in bad_coords], "coordinate_sha256")
        self._remove_partials()
        damaged = self.verify()
        try:
            for tile in damaged:
                self._flag_file(tile).unlink(missing_ok=True)  # no flag file: 0
        except OSError as exc:
            raise _write_failure(self.path, exc) from None
        self.run(executor, progress)
        return bad_meta, bad_coords, damaged

    def _rebuild_metadata(self, names: list[str], key: str = "metadata_sha256") -> None:
        """Rebuild the files ``names`` as the store was made (checked against ``key``)."""
        manifest = self._manifest(key)
        tmp = self.path.parent / f"{self._temp_prefix(self.path)}{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        try:
            tmp.mkdir()
            self._build(tmp)
            for rel in names:
                fresh = tmp / rel
                if not fresh.is_file() or _sha256(fresh).hex() != manifest[rel]:
                    raise StoreError(
                        f"{self.path}: {rel} cannot be rebuilt as it was made (another "
                        "aacas version?); run the sweep again to another --out"
                    )
                (self.path / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(fresh, tmp / (rel + ".new"))
                os.replace(tmp / (rel + ".new"), self.path / rel)
        except OSError as exc:
            raise _write_failure(self.path, exc) from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    # ---- running -------------------------------------------------------------------------
    def run(
        self,
        executor: Executor | None = None,
        progress: Callable[[int], None] | None = None,
    ) -> int:
        """Compute and write every missing tile; return how many tiles were computed."""
        todo = self.missing()
        count = 0
        for tile, values in (executor or InProcess()).run(self.config, self.tiling, todo):
            self.write(tile, values)
            count += 1
            if progress is not None:
                progress(self.tile_cells(tile))
        return count

    def __enter__(self) -> SweepStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
