"""Output folders: where a solve writes, checked before it solves, and written as a whole set.

A solve's outputs (``result.json``, figures, ``gains.json``, time series, ...) form one set that
a reader sees either entirely old or entirely new:

1. :func:`reserve` (the CLI calls it before solving) checks the folder, creates its parents and
   takes a non-blocking ``fcntl.flock`` on ``.<folder>.hevopt-lock`` beside it, so a second run
   into the same folder stops at once (exit 2) instead of mixing its files in. Holding the
   lock, it removes what a killed run left beside the folder (staged sets, see 2).
2. :class:`OutputSet` stages every file in a fresh hidden sibling ``.<folder>.hevopt-new-*``,
   each written, ``fsync``-ed and hashed; ``result.json`` comes last and lists every other
   file's SHA-256 under ``outputs`` (it cannot hold its own hash: its bytes would change).
3. The staged folder then takes the folder's place in one step. POSIX ``rename(2)`` replaces
   a directory only by an *empty* one, so "one step" is Linux's ``renameat2(RENAME_EXCHANGE)``,
   which swaps the two names atomically (a reader opening ``<folder>/result.json`` gets the
   old or the new file, and the old set stays whole until then); the old set, now under the
   hidden name, is deleted afterwards. Where the exchange is not supported (other systems,
   some network file systems) the folder is renamed aside and the staged one renamed in: two
   renames with a moment in which the folder is absent; a run killed in that moment leaves
   the old set aside, and the next run puts it back before cleaning up.

A failure before the exchange (a full disk, a NaN in the result, SIGTERM) removes the staged
folder and leaves the old set as it was. Files of an earlier run that the new set does not have
(another kind's ``gains.json``, say) go with the old set; :attr:`OutputSet.removed` names them.
A folder holding anything that is not a hevopt output (``notes.txt``, a sub-folder) is never
replaced: that is bad input, found before solving.

Files and the folder get the permissions the user's umask gives (0644 and 0755 under 022).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import tempfile
import unicodedata
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ProblemError
from .results import json_bytes, to_jsonable, umask

__all__ = ["NAME_MAX_CHARS", "OutputError", "OutputSet", "abandon_all", "default_out", "output_slug",
           "reserve"]

NAME_MAX_CHARS = 100
"""Longest folder name a problem's ``name`` may become under ``results/``."""

_LOCK = ".hevopt-lock"
_NEW = ".hevopt-new-"
_OLD = ".hevopt-old-"
_SIBLING_SPARE = 32
"""Characters a hidden sibling's name adds to the folder's (``.`` + name + ``.hevopt-new-`` +
8 random characters), which must fit the file system's name limit too."""
_FILE_SPARE = 64
"""Room kept for the longest output file name below the folder, within the path limit."""

_KNOWN = frozenset({"result.json", "gains.json", "timeseries.npz", "trajectory.csv",
                    "trajectory.json"})
"""Names hevopt writes into an output folder (besides figures, ``*.png``): an older folder
without an ``outputs`` list in its ``result.json`` is recognised by them."""


# ---------------------------------------------------------------------------------------------
# the default folder: a slug of the problem's name

def output_slug(name: str, file: object = "") -> str:
    """The folder name under ``results/`` for a problem ``name``.

    Runs of characters other than letters, digits, ``.``, ``_`` and ``-`` become one ``-``;
    leading and trailing ``.``, ``-``, ``_`` are dropped (no hidden folder, no ``..``).

    Raises
    ------
    ProblemError
        Key ``name`` of ``file``, when nothing is left or the slug is longer than
        :data:`NAME_MAX_CHARS`.
    """
    text = unicodedata.normalize("NFKC", name)
    slug = "".join(c if (c.isalnum() or c in "._-") else "\0" for c in text)
    slug = re.sub("\0+", "-", slug).strip(".-_")
    if not slug:
        raise ProblemError(file, "name", name, "a name with a letter or digit is expected: it "
                           "names the output folder results/<name>/")
    if len(slug) > NAME_MAX_CHARS:
        raise ProblemError(file, "name", name, f"at most {NAME_MAX_CHARS} characters are "
                           "allowed: it names the output folder results/<name>/")
    return slug


def default_out(name: str, file: object = "") -> Path:
    """``results/<slug of name>``, relative to the working folder."""
    return Path("results") / output_slug(name, file)


# ---------------------------------------------------------------------------------------------
# checks and the lock

class OutputError(ProblemError):
    """The output folder cannot be used (CLI exit status 2): its path and why."""

    def __init__(self, folder: object, reason: str) -> None:
        self.file, self.key, self.value, self.allowed = str(folder), "--out", str(folder), reason
        Exception.__init__(self, f"output folder {folder} (--out): {reason}")


def _out_error(shown: object, reason: str) -> OutputError:
    return OutputError(shown, reason)


def _os_error(shown: object, exc: OSError, doing: str) -> OutputError:
    what = exc.strerror or str(exc)
    where = f" ({Path(exc.filename).name})" if exc.filename else ""
    return _out_error(shown, f"cannot {doing}: {what}{where}; the folder's earlier outputs, if "
                             "any, are unchanged")


def _manifest(folder: Path) -> set[str]:
    """The file names an earlier hevopt run lists in ``folder/result.json``."""
    try:
        with open(folder / "result.json", "rb") as fh:
            data = json.loads(fh.read(64 << 20))
        names = data.get("outputs", {}) if isinstance(data, dict) else {}
        return {str(n) for n in names} if isinstance(names, dict) else set()
    except (OSError, ValueError):
        return set()


def _is_ours(name: str, manifest: set[str]) -> bool:
    """An earlier run's output, or the temporary of one that a killed run left
    (``.<file>.<random><suffix>``, see :func:`hevopt.results.atomic_write`)."""
    if name.startswith("."):
        name = name[1:].rsplit(".", 2)[0]
    return name in manifest or name in _KNOWN or name.endswith(".png")


def _check(target: Path, shown: object) -> None:
    """What can be known about the folder before anything is created."""
    try:
        name_max = os.pathconf(_existing(target), "PC_NAME_MAX")
        path_max = os.pathconf(_existing(target), "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    for part in target.parts:
        if len(os.fsencode(part)) > name_max:
            raise _out_error(shown, f"a folder name is {len(os.fsencode(part))} bytes long; "
                                    f"at most {name_max} are allowed")
    if len(os.fsencode(target.name)) + _SIBLING_SPARE > name_max:
        raise _out_error(shown, f"the folder's name is too long: at most "
                                f"{name_max - _SIBLING_SPARE} bytes are allowed (its staged "
                                "copy beside it needs a longer name)")
    if len(os.fsencode(str(target))) + _FILE_SPARE > path_max:
        raise _out_error(shown, f"the path is too long: at most {path_max - _FILE_SPARE} bytes "
                                "are allowed")
    cwd = Path(os.path.realpath(os.getcwd()))
    if target == cwd or target in cwd.parents:
        raise _out_error(shown, "the working folder, or one holding it, is not an output folder "
                                "(it would be replaced as a whole); give a folder inside it")
    p = target
    while not os.path.lexists(p):
        p = p.parent
    if not p.is_dir():
        what = "the folder" if p == target else f"{p}"
        raise _out_error(shown, f"{what} is a file; a folder is expected")
    if p == target:
        _check_contents(target, shown)


def _existing(p: Path) -> Path:
    while not os.path.lexists(p):  # lexists never raises (a path too long is "missing")
        p = p.parent
    return p


def _check_contents(target: Path, shown: object) -> None:
    manifest = _manifest(target)
    try:
        entries = sorted(os.scandir(target), key=lambda e: e.name)
    except OSError as exc:
        raise _os_error(shown, exc, "read the folder") from exc
    foreign = [e.name for e in entries
               if not (e.is_file(follow_symlinks=False) and _is_ours(e.name, manifest))]
    if foreign:
        shown_names = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise _out_error(shown, f"the folder holds what is not a hevopt output ({shown_names}) "
                                "and would be replaced as a whole; give a new or empty folder, "
                                "or one written by hevopt")


@dataclass
class Reservation:
    """A locked output folder (see :func:`reserve`)."""

    target: Path
    """The folder, absolute and with symbolic links resolved."""
    shown: str
    """The folder as the user gave it (for messages)."""
    lock_fd: int
    created: list[Path] = field(default_factory=list)
    """Parent folders this run created (removed again if nothing was written)."""
    depth: int = 1
    removed: tuple[str, ...] = ()
    """Files of the folder's earlier set that the last committed set did not have."""

    @property
    def lock_path(self) -> Path:
        return _sibling(self.target, _LOCK)


_HELD: dict[str, Reservation] = {}
"""Folders this process holds the lock of (an flock is per open file, so a second open in the
same process would conflict with the first: :func:`reserve` is re-entrant instead)."""
_STAGES: set[Path] = set()
"""Staged folders not yet committed (for :func:`abandon_all`)."""


def _sibling(target: Path, tag: str) -> Path:
    return target.parent / f".{target.name}{tag}"


def _resolve(out: str | Path) -> Path:
    return Path(os.path.realpath(os.path.abspath(out)))  # never raises, unlike Path.resolve


def _acquire(out: str | Path) -> Reservation:
    target = _resolve(out)
    key = str(target)
    held = _HELD.get(key)
    if held is not None:
        held.depth += 1
        return held
    shown = str(out)
    _check(target, shown)
    created: list[Path] = []
    try:
        missing = [p for p in (target.parent, *target.parent.parents)
                   if not os.path.lexists(p)]
        for p in reversed(missing):
            p.mkdir()
            created.append(p)
        fd = _lock(_sibling(target, _LOCK), shown)
    except OSError as exc:
        _rmdirs(created)
        raise _os_error(shown, exc, "write there") from exc
    except BaseException:
        _rmdirs(created)
        raise
    res = Reservation(target=target, shown=shown, lock_fd=fd, created=created)
    _HELD[key] = res
    try:
        _recover(target)
        _check(target, shown)  # again, now that no other run can change it
    except OSError as exc:
        _release(res)
        raise _os_error(shown, exc, "clean up there") from exc
    except BaseException:
        _release(res)
        raise
    return res


def _lock(path: Path, shown: str) -> int:
    """An exclusive lock on ``path`` (created), checked to be the file still at ``path``: a
    run that finished may unlink it between our open and our flock."""
    for _ in range(10):
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise _out_error(shown, "another hevopt run is writing this folder now (it holds "
                                    f"{path.name}); wait for it or give another --out") from None
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)
    raise _out_error(shown, f"could not lock {path.name}: it keeps being replaced")


def _recover(target: Path) -> None:
    """What a killed run left beside ``target``: an old set renamed aside (the two-rename
    fallback) goes back if the folder is missing; staged sets are deleted."""
    pattern = re.compile(re.escape(f".{target.name}") + f"({re.escape(_NEW)}|{re.escape(_OLD)})"
                         r"\w+$")
    left = sorted((p for p in target.parent.iterdir() if pattern.match(p.name)),
                  key=lambda p: p.stat().st_mtime)
    olds = [p for p in left if _OLD in p.name]
    if olds and not os.path.lexists(target):
        os.rename(olds[-1], target)
        left.remove(olds[-1])
    for p in left:
        shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)


def _rmdirs(created: list[Path]) -> None:
    for p in reversed(created):
        try:
            p.rmdir()
        except OSError:
            break


def _release(res: Reservation) -> None:
    res.depth -= 1
    if res.depth > 0:
        return
    _HELD.pop(str(res.target), None)
    try:
        res.lock_path.unlink(missing_ok=True)  # still ours: we hold the lock
    except OSError:
        pass
    os.close(res.lock_fd)
    if not os.path.lexists(res.target):
        _rmdirs(res.created)


@contextlib.contextmanager
def reserve(out: str | Path) -> Iterator[Reservation]:
    """Check and lock the output folder ``out`` for the duration of the block.

    The CLI holds it from before solving until the outputs are written; an :class:`OutputSet`
    inside the block re-uses the lock.

    Raises
    ------
    ProblemError
        (exit 2) Key ``--out``: a file, a folder that cannot be written, a path too long, a
        folder with other files, or another run holding the lock.
    """
    res = _acquire(out)
    try:
        yield res
    finally:
        _release(res)


def abandon_all() -> None:
    """Delete staged folders and release locks at once (the CLI's SIGTERM handler; the process
    ends right after)."""
    for stage in list(_STAGES):
        shutil.rmtree(stage, ignore_errors=True)
    _STAGES.clear()
    for res in list(_HELD.values()):
        res.depth = 1
        _release(res)


# ---------------------------------------------------------------------------------------------
# the staged set

def _write_file(path: Path, data: bytes) -> None:
    """Write ``data`` to a new file (umask permissions) and flush it to the disk."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)


def _hash_and_sync(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
        os.fsync(fh.fileno())
    return h.hexdigest()


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2``); False where that is not supported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _swap_in(stage: Path, target: Path) -> Path | None:
    """Put ``stage`` in ``target``'s place; returns where the old set now is (or None)."""
    if not os.path.lexists(target):
        os.rename(stage, target)
        return None
    if _exchange(stage, target):
        return stage
    aside = Path(tempfile.mktemp(prefix=f".{target.name}{_OLD}", dir=target.parent))
    os.rename(target, aside)
    os.rename(stage, target)
    return aside


class OutputSet:
    """Stage a solve's output files and put them in place as one set (see the module).

    Use as a context manager: the set is committed when the block ends without an exception,
    and discarded (the folder left as it was) otherwise::

        with OutputSet(out) as s:
            s.result(result)                        # result.json, with `outputs` hashes
            s.figure("bode_open.png", fig)
            write_gains(s.path("gains.json"), g)    # a writer of another module
        s.written                                   # the files' final paths

    Raises
    ------
    ProblemError
        (exit 2) Key ``--out`` when the folder cannot be used or a write fails (a full disk).
    NoSolutionError
        (exit 3) From :meth:`result` / :meth:`json` on a NaN or infinity.
    """

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self.written: list[Path] = []
        self.removed: tuple[str, ...] = ()
        self._names: list[str] = []
        self._result: dict[str, Any] | None = None
        self._res: Reservation | None = None
        self._stage: Path | None = None

    # -- staging ------------------------------------------------------------------------------

    def path(self, name: str) -> Path:
        """The staged path of output ``name``, for a writer that takes a path."""
        if self._stage is None:
            raise RuntimeError("OutputSet.path() outside its with-block")
        if name != Path(name).name or name.startswith(".") or name in self._names:
            raise ValueError(f"not a new plain file name: {name!r}")
        self._names.append(name)
        return self._stage / name

    def bytes(self, name: str, data: bytes) -> Path:
        """Output ``name`` with the given bytes."""
        p = self.path(name)
        _write_file(p, data)
        return p

    def text(self, name: str, text: str) -> Path:
        """Output ``name`` with UTF-8 text."""
        return self.bytes(name, text.encode("utf-8"))

    def json(self, name: str, data: Any) -> Path:
        """Output ``name`` as JSON; NaN or infinity anywhere raises :class:`NoSolutionError`."""
        return self.bytes(name, json_bytes(data, name))

    def result(self, result: Any) -> None:
        """``result.json``: ``result``'s data plus ``outputs`` (every other file's SHA-256),
        written last; NaN or infinity anywhere raises :class:`NoSolutionError` here, before
        anything else is written."""
        json_bytes(result, "result.json")  # the check, now; the file at the end

        data = to_jsonable(result)
        if not isinstance(data, dict):
            raise TypeError("a result must serialise to a JSON object")
        if self._result is not None or "result.json" in self._names:
            raise ValueError("result.json is staged already")
        self._names.insert(0, "result.json")
        self._result = data

    def figure(self, name: str, fig: Any, *, dpi: int = 110) -> Path:
        """A matplotlib figure in the format its suffix names."""
        p = self.path(name)
        fig.savefig(p, dpi=dpi, format=Path(name).suffix[1:] or "png")
        return p

    def npz(self, name: str, arrays: dict[str, Any]) -> Path:
        """Compressed numpy arrays."""
        import numpy as np

        p = self.path(name)
        with open(p, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        return p

    # -- the set ------------------------------------------------------------------------------

    def __enter__(self) -> OutputSet:
        self._res = _acquire(self.out)
        target = self._res.target
        try:
            self._stage = Path(tempfile.mkdtemp(prefix=f".{target.name}{_NEW}",
                                                dir=target.parent))
            _STAGES.add(self._stage)

            os.chmod(self._stage, 0o777 & ~umask())
        except OSError as exc:
            self._discard()
            raise _os_error(self._res.shown, exc, "write there") from exc
        return self

    def __exit__(self, et: Any, ev: BaseException | None, tb: Any) -> None:
        assert self._res is not None
        shown = self._res.shown
        try:
            if et is None:
                self._commit()
        except OSError as exc:
            raise _os_error(shown, exc, "write there") from exc
        finally:
            self._discard()
        if isinstance(ev, OSError):
            raise _os_error(shown, ev, "write there") from ev

    def _discard(self) -> None:
        if self._stage is not None:
            shutil.rmtree(self._stage, ignore_errors=True)
            _STAGES.discard(self._stage)
            self._stage = None
        if self._res is not None:
            _release(self._res)

    def _commit(self) -> None:
        assert self._stage is not None and self._res is not None
        stage, target = self._stage, self._res.target
        hashes = {}
        for name in self._names:
            if name == "result.json" and self._result is not None:
                continue
            if not (stage / name).is_file():
                raise FileNotFoundError(errno.ENOENT, "an output was not written",
                                        str(stage / name))
            hashes[name] = _hash_and_sync(stage / name)
        if self._result is not None:
            data = dict(self._result, outputs=hashes)
            _write_file(stage / "result.json", json_bytes(data, "result.json"))
        extra = sorted(set(os.listdir(stage)) - set(self._names))
        for name in extra:  # a writer's leftovers: not part of the set
            (stage / name).unlink()
        _fsync_dir(stage)
        old = sorted(os.listdir(target)) if target.is_dir() else []
        aside = _swap_in(stage, target)
        _fsync_dir(target.parent)
        if aside is not None:
            shutil.rmtree(aside, ignore_errors=True)
        _STAGES.discard(stage)
        self._stage = None
        self.removed = tuple(n for n in old if n not in self._names and not n.startswith("."))
        self._res.removed = self.removed
        self.written = [self.out / n for n in self._names]
