"""The compiled-code cache of the torque OCP's stage functions (hevopt.jitcache).

A tiny CasADi function goes through the same cache function as the OCP's stage functions, so
the tests compile in a fraction of a second; the cache is always ``tmp_path``
(``HEVOPT_JIT_CACHE``), never the user's.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import subprocess

import casadi as ca
import numpy as np
import pytest

from hevopt.jitcache import compile_functions

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None,
                                reason="no C compiler")

PLANTED_C = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen("%s", "w");
    if (f) { fputs("the planted constructor ran\n", f); fclose(f); }
}
"""


def _tiny(name: str = "tiny") -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function(name, [x], [ca.sin(x) * x[0] + 1.0])


def _agrees(f: ca.Function, g: ca.Function) -> bool:
    x = np.array([0.3, -0.7])
    return bool(np.allclose(np.array(f(x)), np.array(g(x)), rtol=0, atol=1e-14))


def _cached(cache, name: str = "tiny") -> list:
    return sorted(cache.glob(f"hevopt_{name}_*.so"))


def _plant(path, marker) -> None:
    """A valid shared object at ``path`` whose constructor writes ``marker`` when loaded."""
    src = path.with_name("planted.c")
    src.write_text(PLANTED_C % marker.as_posix())
    cc = shutil.which("gcc") or shutil.which("cc")
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(path), str(src)], check=True)
    src.unlink()


def _planted_with_forged_manifest(cache, tmp_path):
    """A compiled tiny function whose cached library is replaced by a planted one, with its
    manifest entry forged to match, as whoever planted it could; ``(function, marker)``."""
    marker = tmp_path / "planted-constructor-ran"
    f = _tiny()
    compile_functions([f])
    (lib,) = _cached(cache)
    _plant(lib, marker)
    manifest = cache / "manifest.json"
    doc = json.loads(manifest.read_text())
    doc["libraries"][lib.name]["library_sha256"] = hashlib.sha256(lib.read_bytes()).hexdigest()
    manifest.write_text(json.dumps(doc))
    return f, marker


@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "jit"
    monkeypatch.setenv("HEVOPT_JIT_CACHE", str(d))
    monkeypatch.delenv("HEVOPT_JIT", raising=False)
    yield d
    if d.exists():
        d.chmod(0o700)  # a read-only folder left behind would stop tmp_path's clean-up


def test_a_library_is_compiled_once_then_loaded_from_the_cache(cache):
    f = _tiny()
    (g,), note = compile_functions([f])
    assert _agrees(f, g) and "0 of 1 from the cache" in note
    (h,), note = compile_functions([f])
    assert _agrees(f, h) and "1 of 1 from the cache" in note
    (lib,) = _cached(cache)
    # the manifest vouches for the library's bytes and the C source it was compiled from
    entry = json.loads((cache / "manifest.json").read_text())["libraries"][lib.name]
    assert entry["library_sha256"] == hashlib.sha256(lib.read_bytes()).hexdigest()
    assert len(entry["source_sha256"]) == 64 and entry["function"] == "tiny"


def test_a_truncated_library_is_recompiled_not_loaded(cache, capsys):
    f = _tiny()
    compile_functions([f])
    (lib,) = _cached(cache)
    whole = lib.read_bytes()
    lib.write_bytes(whole[: len(whole) // 2])
    (g,), note = compile_functions([f])
    assert _agrees(f, g)
    assert "0 of 1 from the cache" in note
    assert lib.read_bytes() == whole  # replaced by a fresh compile
    assert "Traceback" not in capsys.readouterr().err


def test_a_planted_library_is_never_loaded(cache, tmp_path):
    marker = tmp_path / "planted-constructor-ran"
    f = _tiny()
    compile_functions([f])
    (lib,) = _cached(cache)
    genuine = lib.read_bytes()
    # in place of a library the cache's manifest knows
    _plant(lib, marker)
    (g,), _ = compile_functions([f])
    assert not marker.exists()
    assert _agrees(f, g) and lib.read_bytes() == genuine
    # in an empty cache, where the manifest knows nothing
    shutil.rmtree(cache)
    cache.mkdir(mode=0o700)
    _plant(lib, marker)
    (g,), _ = compile_functions([f])
    assert not marker.exists()
    assert _agrees(f, g) and lib.read_bytes() == genuine


@pytest.mark.parametrize("mode", [0o777, 0o770], ids=["world-writable", "group-writable"])
def test_a_cache_others_can_write_is_not_trusted(cache, tmp_path, capsys, mode):
    """Even a planted library with a manifest entry that matches it is not loaded from a
    folder others can write: the compile goes to a private folder, one line says so."""
    f, marker = _planted_with_forged_manifest(cache, tmp_path)
    cache.chmod(mode)
    capsys.readouterr()
    (g,), note = compile_functions([f])
    assert not marker.exists()
    assert _agrees(f, g)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    what = "world-writable" if mode & 0o002 else "group-writable"
    assert what in err[0] and str(cache) in err[0] and "private temporary folder" in err[0]
    assert "private temporary folder" in note
    assert stat.S_IMODE(cache.stat().st_mode) == mode  # left as it is


def test_a_read_only_cache_falls_back_to_a_private_folder(cache, capsys):
    cache.mkdir(mode=0o700)
    cache.chmod(0o500)
    f = _tiny()
    (g,), note = compile_functions([f])
    assert _agrees(f, g)
    assert list(cache.iterdir()) == []  # nothing written, even by a user that could
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not writable" in err[0] and str(cache) in err[0], err
    assert "private temporary folder" in err[0] and "private temporary folder" in note
    # a read-only cache that holds the library: loaded from it, nothing to say
    cache.chmod(0o700)
    compile_functions([f])
    cache.chmod(0o500)
    capsys.readouterr()
    (g,), note = compile_functions([f])
    assert _agrees(f, g) and "1 of 1 from the cache" in note
    assert capsys.readouterr().err == ""


def test_a_cache_that_is_a_symlink_is_not_followed(cache, tmp_path, capsys):
    real = tmp_path / "elsewhere"
    real.mkdir(mode=0o700)
    cache.symlink_to(real)
    f = _tiny()
    (g,), note = compile_functions([f])
    assert _agrees(f, g) and list(real.iterdir()) == []
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "symbolic link" in err[0], err


def test_a_failed_compilation_leaves_no_compiler_running(cache, tmp_path, monkeypatch):
    """The first compiler fails at once; the others are still running then: every one of
    them has ended (and been waited for) when the call returns the uncompiled functions."""
    fake = tmp_path / "cc"
    real = shutil.which("gcc") or shutil.which("cc")
    fake.write_text("#!/bin/sh\ncase \"$*\" in *tiny_a*) exit 1;; esac\nsleep 1\n"
                    f"exec {real} \"$@\"\n")
    fake.chmod(0o755)
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: str(fake))
    procs: list[subprocess.Popen] = []
    popen = subprocess.Popen

    class Recorded(popen):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            procs.append(self)

    monkeypatch.setattr(subprocess, "Popen", Recorded)
    fs = [_tiny(f"tiny_{c}") for c in "abc"]
    out, note = compile_functions(fs)
    assert out == fs and "compilation failed" in note
    assert len(procs) == 3
    assert all(p.returncode is not None for p in procs)
    assert _cached(cache, "tiny_*") == []


def test_the_cache_folder_and_its_files_are_the_users_alone(cache):
    compile_functions([_tiny()])
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700
    for p in cache.iterdir():
        st = os.lstat(p)
        assert stat.S_ISREG(st.st_mode) and st.st_uid == os.geteuid()
        assert stat.S_IMODE(st.st_mode) & 0o022 == 0, p


def test_a_cache_owned_by_another_user_is_not_trusted(cache, tmp_path, capsys, monkeypatch):
    """A folder another user owns (seen as such by making this process another uid to the
    check) is not read: a planted library with a forged manifest entry is never loaded."""
    import hevopt.jitcache

    f, marker = _planted_with_forged_manifest(cache, tmp_path)
    other = os.geteuid() + 4242
    monkeypatch.setattr(hevopt.jitcache.os, "geteuid", lambda: other)
    capsys.readouterr()
    (g,), note = compile_functions([f])
    assert not marker.exists()
    assert _agrees(f, g)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "owned by another user" in err[0], err
    assert "private temporary folder" in note


def test_a_first_compile_says_so_once(cache, capsys):
    """A first run compiles for seconds: one line says so, and where the result is kept; a
    second build of the same functions loads them and says nothing."""
    from hevopt import jitcache

    jitcache._said.clear()
    compile_functions([_tiny("first_compile")])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "compiling 1 function to C once" in err[0] and str(cache) in err[0]
    (g,), note = compile_functions([_tiny("first_compile")])
    assert "1 of 1 from the cache" in note and capsys.readouterr().err == ""
