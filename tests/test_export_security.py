"""The C export is inert against hostile gains files and validates its identifiers.

Every string of a gains file can be anything a JSON string holds; none of it may change the
code the template writes. The checks use the compiler itself: the strict flags of the project
(any warning, e.g. ``-Wcomment`` on ``/*`` or ``-Wtrigraphs``, fails), the object's symbols
(``nm``: exactly the documented API, nothing undefined such as ``system``) and the preprocessed
text (identical to the template's for the same numbers: no smuggled directive or token).
"""

from __future__ import annotations

import itertools
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.codegen import MAX_PREFIX_LENGTH, c_comment_text
from hevopt.gains import parameters_digest

CC = shutil.which("cc") or shutil.which("gcc")
NM = shutil.which("nm")
needs_cc = pytest.mark.skipif(CC is None or NM is None, reason="no C compiler or nm on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
API = ("init", "step", "ripple_compensation", "saturate")


@pytest.fixture(scope="module")
def valid_doc(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("fixed")
    assert main(["solve", str(PROBLEMS / "fixed-gain-evaluation.toml"), "--out", str(out),
                 "--quiet", "--no-figures"]) == 0
    return json.loads((out / "gains.json").read_text())


def _export(doc: dict, folder: Path, prefix: str = "hevopt_ctrl") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    g = folder / "gains.json"
    g.write_text(json.dumps(doc))
    status = main(["export", "c", str(g), "--out", str(folder / "c"), "--prefix", prefix])
    assert status == 0
    return folder / "c"


def _compile(cdir: Path, prefix: str = "hevopt_ctrl") -> set[tuple[str, str]]:
    """Compile with the strict flags; the object's symbols as (name, nm type)."""
    obj = cdir / "ctrl.o"
    res = subprocess.run([CC, *STRICT, "-c", f"{prefix}.c", "-o", str(obj)], cwd=cdir,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    nm = subprocess.run([NM, "-P", str(obj)], capture_output=True, text=True, check=True)
    syms = set()
    for line in nm.stdout.splitlines():
        name, kind = line.split()[:2]
        syms.add((name[1:] if sys.platform == "darwin" else name, kind))
    return syms


def _preprocessed(cdir: Path, prefix: str = "hevopt_ctrl") -> tuple[str, list[str]]:
    """The preprocessed text with every directive kept (-dD -dI), and its directive lines."""
    res = subprocess.run([CC, "-std=c99", "-E", "-P", "-dD", "-dI", f"{prefix}.c"], cwd=cdir,
                         capture_output=True, text=True, check=True)
    directives = [ln.strip() for ln in res.stdout.splitlines() if ln.lstrip().startswith("#")]
    return " ".join(res.stdout.split()), directives


def _assert_only_api(syms: set[tuple[str, str]], prefix: str = "hevopt_ctrl") -> None:
    assert {name for name, _ in syms} == {f"{prefix}_{f}" for f in API}, syms
    assert all(kind == "T" for _, kind in syms), syms  # defined, global code; nothing undefined


@pytest.fixture(scope="module")
def baseline(valid_doc, tmp_path_factory):
    """The template's own preprocessed text for the valid file's numbers."""
    if CC is None:
        pytest.skip("no C compiler on this machine")
    cdir = _export(valid_doc, tmp_path_factory.mktemp("baseline"))
    return _preprocessed(cdir)


# ---------------------------------------------------------------------------------------------
# the one function that makes text inert

@pytest.mark.parametrize("text", [
    "x */ int evil; /*", "a/*b", "a*/b", "rad/s", "k1 = i02/(i01 - i02)", "u[k] = -150.0 * y[k-1]",
    "??/", "???/", "a ??= b", "back\\slash", "line\\\nsplice", "new\nline", "cr\rlf", "tab\t",
    "\u202etxt.exe", "caf\u00e9", "\u2028", "\x00nul", "*", "/", "?", "**//", "",
])
def test_comment_text_is_inert(text):
    out = c_comment_text(text)
    assert all(" " <= ch <= "~" for ch in out)  # printable ASCII only: no newline, no bidi
    for seq in ("/*", "*/", "//", "??", "\\"):
        assert seq not in out
    # nothing at either end can pair with the template's neighbouring character
    assert out[:1] not in ("*", "/", "?") and out[-1:] not in ("*", "/", "?")
    assert len(out) <= 200


def test_comment_text_keeps_ordinary_text_readable():
    assert c_comment_text("w_rel [rad/s]") == "w_rel [rad/s]"
    assert c_comment_text("u[k] = -150.0 * y[k-1]") == "u[k] = -150.0 * y[k-1]"
    assert c_comment_text("a*/b") == "a* /b"
    assert c_comment_text("caf\u00e9\n") == "caf<U+00E9><U+000A>"


# ---------------------------------------------------------------------------------------------
# the exploit of the issue, end to end

INJECTION = ('x */\n#include <stdlib.h>\n__attribute__((constructor)) static void pwn(void) '
             '{ if (system("touch PWNED")) {} }\n/* ')


@needs_cc
def test_problem_name_cannot_inject_code(valid_doc, tmp_path, baseline):
    doc = json.loads(json.dumps(valid_doc))
    doc["problem"]["name"] = INJECTION
    doc["controller"]["law"] = "*/ int hevopt_extra = 1; /*"
    doc["controller"]["inputs"][0]["units"] = "rad/s ??/\n#define X 1"
    cdir = _export(doc, tmp_path)
    (cdir / "main.c").write_text('#include "hevopt_ctrl.h"\nint main(void) { double r[2]; '
                                 'hevopt_ctrl_ripple_compensation(1.0, r); return 0; }\n')
    _assert_only_api(_compile(cdir))
    assert _preprocessed(cdir) == baseline
    res = subprocess.run([CC, *STRICT, "-o", "prog", "main.c", "hevopt_ctrl.c"], cwd=cdir,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    subprocess.run([str(cdir / "prog")], cwd=cdir, check=True)
    assert not (cdir / "PWNED").exists()


# ---------------------------------------------------------------------------------------------
# property: any string anywhere, same code

HOSTILE = ["*/", "/*", "//", "??/", "??=", "?", "\\", "\\\n", "\n", "\r", "\n#include <stdlib.h>\n",
           "\n#define hevopt_ctrl_step evil\n", "_Pragma(\"once\")", "#", "\"", "'", "\u202e",
           "\u2066", "\u2028", "\x00", "\x0c", "\u00e9", "\U0001f600", "\ufeff", "int x;"]
TEXT = st.lists(st.one_of(st.text(max_size=8), st.sampled_from(HOSTILE)), max_size=6).map("".join)
IDENT = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True)
UTC = st.from_regex(r"[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}(\.[0-9]{1,6})?Z",
                    fullmatch=True)


def _free_text_paths(doc: dict) -> list[tuple]:
    """JSON paths of every string the schema leaves free."""
    paths = [("problem", "name"), ("problem", "file"), ("problem", "objective"),
             ("generator", "version"), ("model", "vehicle"), ("controller", "law"),
             ("actuation", "ripple_compensation", "law"), ("discrete", "method"),
             ("discrete", "difference_equation"), ("controller", "gain_units", 0, 0)]
    for side in ("inputs", "outputs"):
        for i, _ in enumerate(doc["controller"][side]):
            paths += [("controller", side, i, k) for k in ("units", "definition", "sign")]
    paths += [("actuation", "motors", i) for i, _ in enumerate(doc["actuation"]["motors"])]
    paths += [("model", "parameter_units", k) for k in doc["model"]["parameter_units"]]
    paths += [("generator", "versions", k) for k in doc["generator"]["versions"]]
    return paths


def _set(doc: dict, path: tuple, value: object) -> None:
    tgt = doc
    for k in path[:-1]:
        tgt = tgt[k]
    tgt[path[-1]] = value


_COUNTER = itertools.count()


@needs_cc
@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_any_strings_give_the_same_code(valid_doc, baseline, tmp_path, data):
    doc = json.loads(json.dumps(valid_doc))
    for path in _free_text_paths(doc):
        _set(doc, path, data.draw(TEXT, label=".".join(map(str, path))))
    if not doc["generator"]["version"]:
        doc["generator"]["version"] = "x"  # the schema asks for at least one character
    doc["created_utc"] = data.draw(UTC, label="created_utc")
    names = data.draw(st.lists(IDENT, min_size=2, max_size=2, unique=True), label="names")
    doc["controller"]["inputs"][0]["name"], doc["controller"]["outputs"][0]["name"] = names
    # parameter names are free too; the digest follows them
    keys = data.draw(st.lists(TEXT, min_size=4, max_size=4, unique=True), label="parameters")
    doc["model"]["parameters"] = dict(zip(keys, doc["model"]["parameters"].values(), strict=True))
    doc["model"]["parameters_digest"] = parameters_digest(doc["model"]["parameters"])
    cdir = _export(doc, tmp_path / f"ex{next(_COUNTER)}")
    _assert_only_api(_compile(cdir))
    text, directives = _preprocessed(cdir)
    assert directives == baseline[1]
    assert text == baseline[0]


# ---------------------------------------------------------------------------------------------
# the prefix

@pytest.mark.parametrize("prefix", [
    "int", "double", "_Bool", "restrict", "inline",        # keywords
    "_ctrl", "__ctrl", "_Ctrl",                            # reserved: leading underscore
    "strx", "isa", "tox", "memo", "wcsx", "atomic",        # reserved library names (C99 7.26)
    "eX", "E1", "sig", "sigx", "lc", "prix",               # reserved macro names once upper-cased
    "1ctrl", "my-ctrl", "ctrl;", "ctrl ", "ctrl\n", "", "ctrl\u00e9",
    "a" * (MAX_PREFIX_LENGTH + 1),
])
def test_export_rejects_a_bad_prefix(valid_doc, tmp_path, capsys, prefix):
    g = tmp_path / "gains.json"
    g.write_text(json.dumps(valid_doc))
    capsys.readouterr()
    assert main(["export", "c", str(g), "--out", str(tmp_path / "c"), "--prefix", prefix]) == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hevopt: error: ") and "--prefix" in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "c").exists()


@needs_cc
@pytest.mark.parametrize("prefix", ["c", "ctrl_v2", "a" * MAX_PREFIX_LENGTH])
def test_export_accepts_a_good_prefix(valid_doc, tmp_path, prefix):
    cdir = _export(valid_doc, tmp_path, prefix=prefix)
    assert sorted(p.name for p in cdir.iterdir()) == [f"{prefix}.c", f"{prefix}.h"]
    _assert_only_api(_compile(cdir, prefix), prefix)


def test_export_into_an_unwritable_place_is_one_line(valid_doc, tmp_path, capsys):
    g = tmp_path / "gains.json"
    g.write_text(json.dumps(valid_doc))
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    capsys.readouterr()
    assert main(["export", "c", str(g), "--out", str(blocker / "c")]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and "cannot write" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "gains.json"]


def test_longest_prefix_keeps_the_functions_distinct_in_31_characters():
    from hevopt.codegen import API_FUNCTIONS

    def distinct(n: int) -> bool:
        names = [f"{'p' * n}_{f}" for f in API_FUNCTIONS]
        return len({name[:31] for name in names}) == len(names)

    assert distinct(MAX_PREFIX_LENGTH) and not distinct(MAX_PREFIX_LENGTH + 1)
