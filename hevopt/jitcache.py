"""Compiled CasADi functions, cached on disk: what is loaded is what was compiled.

The torque OCP's stage functions are compiled to C shared libraries (the system's C compiler,
:data:`JIT_FLAGS`) and kept in a cache folder (:func:`jit_cache_dir`) under the hash of their
generated C code, so that a second build of the same NLP (a sweep's Dask worker, the next
run) loads them in milliseconds instead of compiling for seconds.

Loading a shared library runs code (its constructors) in this process, so the cache loads a
file only when two independent checks pass:

Permissions: who could have written it.
    The folder must be a real folder (not a symbolic link: it is opened with ``O_NOFOLLOW``,
    and every file is then opened relative to that descriptor), owned by the user, and not
    writable by the group or others; it is created with mode 0700 (an existing one that others
    may read but not write is used as it is). Each file is opened with ``O_NOFOLLOW`` and
    checked on the open descriptor (``fstat``): a regular file, owned by the user, not group-
    or world-writable. This is what keeps *other users* out: nobody else
    can put a file there, or swap one. A folder that fails these checks is not read at all:
    the functions are compiled in a private temporary folder (``mkdtemp``, mode 0700) and not
    cached, and one line on stderr says so.
Manifest: whether the file is the one that was compiled.
    ``manifest.json`` in the folder records, for each library written after a successful
    compile, the SHA-256 of its C source (also the key in its file name, with the compiler
    flags and CasADi's version) and of the library itself. A library is loaded only when its
    entry's source hash is the hash of the code generated now and the SHA-256 of the bytes
    read from the checked descriptor is the entry's; those very bytes are what is loaded (from
    a private temporary copy, so the file cannot change between the check and the load).
    Anything else is recompiled and replaced. This protects against a truncated or corrupted
    library (a crash, a full disk, two hevopt processes at once, an older hevopt's files) and
    against a library that merely has the expected name. It does not protect against someone
    who can write as the user: they could write a matching manifest too, but they can also
    edit hevopt itself. The manifest lives in the cache folder, so its worth rests on the
    permission checks above.

Libraries are compiled in a private temporary folder and copied into the cache under a
temporary name, then renamed (atomic), and only then entered in the manifest (updated under
an ``flock``, written to a temporary file and renamed). A cache that cannot be written
(read-only) is still read; what is missing is compiled in a private temporary folder, with
one line on stderr. When nothing can be compiled (no compiler, a failed compile, no private
folder) the uncompiled functions are returned (CasADi's virtual machine evaluates them), with
one line on stderr; never a traceback.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import secrets
import shutil
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

__all__ = ["JIT_FLAGS", "compile_functions", "jit_cache_dir"]

JIT_FLAGS = ("-O1",)
"""C compiler flags of the stage functions (-O1: about 8x the virtual machine's speed; -O2
compiles 40 % longer for no measurable gain)."""

MANIFEST = "manifest.json"
_LOCK = "manifest.lock"
_FORMAT = "hevopt-jit-manifest"
_MAX_MANIFEST_BYTES = 4 << 20
_MAX_LIBRARY_BYTES = 256 << 20

_said: set[str] = set()
"""Fallback lines already printed by this process (each is printed once)."""


def jit_cache_dir() -> Path:
    """Where compiled functions are kept: ``$HEVOPT_JIT_CACHE``, else
    ``$XDG_CACHE_HOME/hevopt/jit`` (``~/.cache/hevopt/jit``)."""
    env = os.environ.get("HEVOPT_JIT_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hevopt" / "jit"


def _say(line: str) -> None:
    """One line on stderr, once per process."""
    line = " ".join(line.split())
    if line not in _said:
        _said.add(line)
        print(f"hevopt: note: {line}", file=sys.stderr, flush=True)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class _Unit:
    """One function to compile: its generated C code and the library's file name."""

    function: ca.Function
    code: str
    source_sha256: str
    library: str

    @classmethod
    def of(cls, f: ca.Function) -> _Unit:
        cg = ca.CodeGenerator(f"hevopt_{f.name()}")
        cg.add(f)
        code = cg.dump()
        key = _sha256((code + " ".join(JIT_FLAGS) + ca.__version__).encode())[:24]
        return cls(f, code, _sha256(code.encode()), f"hevopt_{f.name()}_{key}.so")

    def entry(self, library_sha256: str, size: int, cc: str) -> dict[str, Any]:
        return {"function": self.function.name(), "source_sha256": self.source_sha256,
                "library_sha256": library_sha256, "size_bytes": size,
                "flags": list(JIT_FLAGS), "casadi": ca.__version__, "compiler": cc}


def _untrusted(fd: int) -> str | None:
    """Why the open file or folder ``fd`` is not to be trusted (``"world-writable"`` ...),
    or ``None``."""
    st = os.fstat(fd)
    if st.st_uid != os.geteuid():
        return f"owned by another user (uid {st.st_uid})"
    if st.st_mode & stat.S_IWOTH:
        return "world-writable"
    if st.st_mode & stat.S_IWGRP:
        return "group-writable"
    return None


class _Cache:
    """The cache folder, opened once: ``fd`` (``None`` when it cannot be used), whether its
    files may be read (``trusted``) and written (``writable``), and why not (``reason``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd: int | None = None
        self.trusted = self.writable = False
        self.reason = ""
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            os.mkdir(path, 0o700)
        except FileExistsError:
            pass
        except OSError as exc:
            self.reason = f"cannot be created ({exc.strerror})"
            return
        try:
            self.fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
        except OSError as exc:
            # a symbolic link: ELOOP, or ENOTDIR with O_DIRECTORY (Linux)
            link = exc.errno in (errno.ELOOP, errno.ENOTDIR) and path.is_symlink()
            self.reason = ("a symbolic link" if link else "not a folder"
                           if exc.errno == errno.ENOTDIR else f"not readable ({exc.strerror})")
            return
        why = _untrusted(self.fd)
        if why is not None:
            self.reason = why
            return
        self.trusted = True
        mode = os.fstat(self.fd).st_mode
        # the owner's write bit is honoured even where the system would let the user write
        # (root), and access() sees a read-only file system
        self.writable = bool(mode & stat.S_IWUSR) and os.access(path, os.W_OK)
        if not self.writable:
            self.reason = "not writable (read-only)"

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    # -- reading -------------------------------------------------------------------------------
    def _read(self, name: str, limit: int) -> bytes | None:
        """The bytes of the cache's file ``name`` if it is a regular file of the user's that
        no one else can write (checked on the open descriptor, no symbolic link followed)."""
        assert self.fd is not None
        try:
            fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK, dir_fd=self.fd)
        except OSError:
            return None
        with os.fdopen(fd, "rb") as fh:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode) or st.st_size > limit or _untrusted(fd):
                return None
            data = fh.read(limit + 1)
        return data if len(data) <= limit else None

    def manifest(self) -> dict[str, dict[str, Any]]:
        """The manifest's entries by library file name (empty when missing or malformed)."""
        if not self.trusted:
            return {}
        raw = self._read(MANIFEST, _MAX_MANIFEST_BYTES)
        try:
            doc = json.loads(raw) if raw is not None else {}
        except ValueError:
            return {}
        libs = doc.get("libraries") if isinstance(doc, dict) and doc.get("format") == _FORMAT \
            else None
        if not isinstance(libs, dict):
            return {}
        return {k: v for k, v in libs.items() if isinstance(k, str) and isinstance(v, dict)}

    def verified(self, unit: _Unit, entries: dict[str, dict[str, Any]]) -> bytes | None:
        """The cached library of ``unit`` if the manifest vouches for these very bytes."""
        e = entries.get(unit.library)
        if not self.trusted or e is None or e.get("source_sha256") != unit.source_sha256 \
                or e.get("flags") != list(JIT_FLAGS) or e.get("casadi") != ca.__version__:
            return None
        data = self._read(unit.library, _MAX_LIBRARY_BYTES)
        if data is None or _sha256(data) != e.get("library_sha256"):
            return None
        return data

    # -- writing -------------------------------------------------------------------------------
    def _write_new(self, name: str, data: bytes, mode: int) -> None:
        """``data`` into the cache as ``name``: a fresh temporary file, then a rename."""
        assert self.fd is not None
        tmp = f".{name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, mode,
                     dir_fd=self.fd)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, name, src_dir_fd=self.fd, dst_dir_fd=self.fd)
        except BaseException:
            try:
                os.unlink(tmp, dir_fd=self.fd)
            except OSError:
                pass
            raise

    def _exists(self, name: str) -> bool:
        try:
            os.stat(name, dir_fd=self.fd, follow_symlinks=False)
        except OSError:
            return False
        return True

    def store(self, unit: _Unit, data: bytes, cc: str) -> None:
        """Put a freshly compiled library into the cache and enter it in the manifest;
        on failure the cache counts as not writable from then on."""
        if not self.writable:
            return
        try:
            self._write_new(unit.library, data, 0o700)
            lock = os.open(_LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o600, dir_fd=self.fd)
            try:
                _flock(lock)
                libs = {k: v for k, v in self.manifest().items() if self._exists(k)}
                libs[unit.library] = unit.entry(_sha256(data), len(data), cc)
                doc = {"format": _FORMAT, "version": 1, "libraries": libs}
                self._write_new(MANIFEST, json.dumps(doc, indent=1).encode(), 0o600)
            finally:
                os.close(lock)  # releases the lock
        except OSError as exc:
            self.writable = False
            self.reason = f"not writable ({exc.strerror})"


def _flock(fd: int) -> None:
    try:
        import fcntl  # noqa: PLC0415 - POSIX only
    except ImportError:  # pragma: no cover
        return
    fcntl.flock(fd, fcntl.LOCK_EX)


def _compile(cc: str, units: Sequence[_Unit], tmpdir: Path) -> list[Path] | str:
    """Compile ``units`` in parallel in ``tmpdir``: the libraries, or why not. Every compiler
    started has ended when this returns (the others are stopped after a failure)."""
    procs: list[tuple[subprocess.Popen[bytes], Path]] = []
    try:
        for i, u in enumerate(units):
            src = tmpdir / f"{i}_{u.function.name()}.c"
            src.write_text(u.code, encoding="utf-8")
            out = tmpdir / f"{i}_{u.library}"
            procs.append((subprocess.Popen(
                [cc, *JIT_FLAGS, "-shared", "-fPIC", "-o", str(out), str(src), "-lm"],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE),
                out))
        for proc, _ in procs:
            _, err = proc.communicate()
            if proc.returncode != 0:
                text = " ".join(err.decode(errors="replace").split())
                return f"compilation failed: {text[:200] or f'exit status {proc.returncode}'}"
        return [out for _, out in procs]
    except OSError as exc:
        return f"compilation failed: {exc.strerror or exc}"
    finally:
        for proc, _ in procs:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            if proc.stderr is not None:
                proc.stderr.close()


def _load(name: str, path: Path) -> ca.Function | None:
    try:
        return ca.external(name, str(path))
    except RuntimeError:
        return None


def compile_functions(functions: Sequence[ca.Function]) -> tuple[list[ca.Function], str]:
    """Compile SX functions to a shared library each (in parallel), cached (module docstring).

    Returns the loaded functions and a note on what was done; when nothing can be compiled,
    the functions as they were and the reason (also said in one line on stderr).
    """
    functions = list(functions)
    if os.environ.get("HEVOPT_JIT", "1") == "0":
        return functions, "off (HEVOPT_JIT=0)"
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        _say("no C compiler found: the OCP's stage functions are evaluated uncompiled (slower)")
        return functions, "off (no C compiler found)"
    t0 = time.perf_counter()
    units = [_Unit.of(f) for f in functions]
    cache = _Cache(jit_cache_dir())
    try:
        try:
            tmp = tempfile.TemporaryDirectory(prefix="hevopt_jit_")
        except OSError as exc:
            _say(f"no private temporary folder for the compiled stage functions "
                 f"({exc.strerror}): they are evaluated uncompiled (slower)")
            return functions, f"off (no private temporary folder: {exc.strerror})"
        with tmp:
            tmpdir = Path(tmp.name)
            loaded: list[ca.Function | None] = [None] * len(units)
            entries = cache.manifest()
            for i, u in enumerate(units):
                data = cache.verified(u, entries)
                if data is not None:
                    # load the bytes that were checked, not the file, which could change
                    copy = tmpdir / f"{i}_cached_{u.library}"
                    copy.write_bytes(data)
                    loaded[i] = _load(u.function.name(), copy)
            hits = sum(f is not None for f in loaded)
            todo = [i for i, f in enumerate(loaded) if f is None]
            if todo and cache.trusted and cache.writable:
                # a first run would compile in silence (5-20 s on two cores); a cache that
                # cannot keep them is reported after the compile instead
                _say(f"compiling {len(todo)} function{'s' if len(todo) > 1 else ''} to C once "
                     f"(about 5-20 s; cached in {cache.path})")
            built = _compile(cc, [units[i] for i in todo], tmpdir) if todo else []
            if isinstance(built, str):
                _say(f"{built}; the OCP's stage functions are evaluated uncompiled (slower)")
                return functions, f"off ({built})"
            for i, out in zip(todo, built, strict=True):
                f = _load(units[i].function.name(), out)
                if f is None:
                    _say("a compiled stage function could not be loaded: the OCP's stage "
                         "functions are evaluated uncompiled (slower)")
                    return functions, "off (a compiled library could not be loaded)"
                loaded[i] = f
                cache.store(units[i], out.read_bytes(), cc)
    finally:
        cache.close()
    wall = time.perf_counter() - t0
    flags = " ".join(JIT_FLAGS)
    if todo and not (cache.trusted and cache.writable):
        why = f"the JIT cache {cache.path} is {cache.reason}"
        _say(f"{why}: compiled {len(todo)} stage function{'s' if len(todo) > 1 else ''} in a "
             f"private temporary folder instead (not cached)")
        note = (f"compiled ({flags}) in a private temporary folder, not cached ({why}), "
                f"{hits} of {len(units)} from the cache, {wall:.2f} s")
    else:
        note = (f"compiled ({flags}), {hits} of {len(units)} from the cache {cache.path}, "
                f"{wall:.2f} s")
    return [f for f in loaded if f is not None], note
