"""``hevopt init KIND``: a complete, commented problem file to start from, for every kind.

The templates are package data (``hevopt/data/templates/<kind>.toml``): each solves as written on
the reference vehicle and says, beside every key, what it means, its unit, its default and where
its value comes from (or that it is an assumption).

A problem names its vehicle by a path relative to itself (:func:`hevopt.problem.load_problem`),
and there is no name for the packaged reference vehicle, so ``init`` always writes the vehicle
file beside the problem: ``reference-vehicle.toml`` (the catalogue's name, so that several
problems in one folder share it), or the name given with ``--vehicle``. A vehicle file already
there with the same content is left as it is. A study also gets its base problem,
``<name>-base.toml`` (the event template).

Every file name comes from the command line, never from a file's content, and all files go into
the folder of ``--out``; each is written atomically, and an existing file is refused (exit 2)
unless ``force``.
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from .errors import ProblemError

__all__ = ["DEFAULT_VEHICLE_FILE", "REFERENCE_VEHICLE_FILE", "template_kinds", "template_text",
           "write_template"]

REFERENCE_VEHICLE_FILE = "reference-vehicle.toml"
"""The vehicle file written beside a problem without ``--vehicle`` (the name the templates use)."""

DEFAULT_VEHICLE_FILE = "vehicle.toml"
"""The vehicle file of ``--vehicle`` without a name: a copy of the reference vehicle to edit."""

_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]{0,94}\.toml")
_NAME_LINE = re.compile(r'^name = "reference-vehicle"', re.M)
_VEHICLE_LINE = re.compile(r'^vehicle = "reference-vehicle\.toml"', re.M)
_BASE_LINE = re.compile(r'^base = "study-base\.toml"', re.M)


def _templates() -> Traversable:
    return resources.files("hevopt") / "data" / "templates"


def template_kinds() -> tuple[str, ...]:
    """The kinds with a template: every kind of :data:`hevopt.problem.KINDS`."""
    from .problem import KINDS

    return tuple(k for k in KINDS if (_templates() / f"{k}.toml").is_file())


def template_text(kind: str) -> str:
    """The template of ``kind`` as shipped (its vehicle ``reference-vehicle.toml``).

    Raises
    ------
    ProblemError
        For a kind without a template, naming the kinds that have one.
    """
    kinds = template_kinds()
    if kind not in kinds:
        raise ProblemError("", "KIND", kind, "one of " + ", ".join(kinds) + " is expected")
    return (_templates() / f"{kind}.toml").read_text(encoding="utf-8")


def _reference_vehicle_text() -> str:
    return (resources.files("hevopt") / "data" / REFERENCE_VEHICLE_FILE).read_text(
        encoding="utf-8")


@dataclass(frozen=True)
class _File:
    path: Path
    text: str
    shared: bool = False
    """A vehicle file: one already there with the same text is kept, not refused."""


def _file_name(option: str, value: str) -> str:
    """A plain file name (no folder), safe to write beside the problem file."""
    if not _NAME.fullmatch(value) or value in (".toml", "..toml"):
        raise ProblemError("", option, value, "a file name ending in .toml, of letters, digits, "
                                              "'.', '_' and '-' (no folder: it is written beside "
                                              "the problem file), at most 100 characters")
    return value


def write_template(kind: str, out: str | Path | None = None, *, vehicle: str | None = None,
                   force: bool = False) -> list[Path]:
    """Write the template of ``kind`` and the files it includes; ``hevopt init``.

    Parameters
    ----------
    kind
        A problem kind (:func:`template_kinds`).
    out
        The problem file to write (default ``<kind>.toml`` in the current folder); it must end
        in ``.toml``. The other files go into the same folder.
    vehicle
        The vehicle file's name (a plain name, beside ``out``); default
        :data:`REFERENCE_VEHICLE_FILE`. Either way it is a copy of the reference vehicle, each
        number with its source, for you to edit.
    force
        Overwrite existing files.

    Returns
    -------
    list of Path
        The files written (a vehicle file kept as it was is not among them).

    Raises
    ------
    ProblemError
        An unknown kind, a bad name, an existing file (without ``force``) or a file that cannot
        be written; nothing is written then.
    """
    text = template_text(kind)
    target = Path(out) if out is not None else Path(f"{kind}.toml")
    if target.suffix != ".toml" or not target.stem:
        raise ProblemError("", "--out", str(target), "a problem file name ending in .toml")
    folder = target.parent
    vname = _file_name("--vehicle", vehicle if vehicle is not None else REFERENCE_VEHICLE_FILE)
    files = []
    if kind == "study":
        base = f"{target.stem}-base.toml"
        if not _NAME.fullmatch(base):
            raise ProblemError("", "--out", str(target), "a study's file name of letters, digits, "
                                                         "'.', '_' and '-' (its base problem is "
                                                         "written beside it as <name>-base.toml)")
        text = _BASE_LINE.sub(f'base = "{base}"', text, count=1)
        files.append(_File(folder / base, _retarget(template_text("event"), vname, base)))
    files.insert(0, _File(target, _retarget(text, vname, target.name)))
    vtext = _reference_vehicle_text()
    if vname != REFERENCE_VEHICLE_FILE:  # a copy to edit: results are labelled with its name
        vtext = _NAME_LINE.sub(f'name = "{Path(vname).stem}"   # your vehicle: results carry '
                               'this name', vtext, count=1)
    files.append(_File(folder / vname, vtext, shared=True))
    names = [f.path.name for f in files]
    if len(set(names)) != len(names):
        raise ProblemError("", "--vehicle", vname, "a name other than the problem file's "
                                                   "(and a study's base file's)")
    todo = [f for f in files if not _unchanged(f, force)]
    written: list[Path] = []
    created: list[Path] = []
    try:
        for f in todo:
            new = not f.path.exists()
            _write(f.path, f.text, force)
            written.append(f.path)
            if new:
                created.append(f.path)
    except BaseException:
        for p in created:  # a failed init adds no files (what --force replaced stays replaced)
            p.unlink(missing_ok=True)
        raise
    return written


def _retarget(text: str, vehicle: str, file_name: str) -> str:
    """The template with its vehicle file and the file name its header solves."""
    text = _VEHICLE_LINE.sub(f'vehicle = "{vehicle}"', text, count=1)
    return re.sub(r"(?m)^(# Solve it with:  hevopt solve )\S+\.toml", rf"\g<1>{file_name}",
                  text, count=1)


def _unchanged(f: _File, force: bool) -> bool:
    """True for a shared file already there as it would be written; raises for any other file
    that exists (unless ``force`` and it is a regular file)."""
    if not f.path.exists() and not f.path.is_symlink():
        return False
    regular = f.path.is_file() and not f.path.is_symlink()
    if f.shared and regular:
        try:
            if f.path.read_text(encoding="utf-8") == f.text:
                return True
        except (OSError, UnicodeDecodeError):
            pass
    if force and regular:
        return False
    if not regular:
        what = "exists and is not a regular file (a symbolic link, a folder, ...)"
    elif f.shared:
        what = ("exists with other content; choose another name with --vehicle NAME, or pass "
                "--force to overwrite it")
    else:
        what = "exists; pass --force to overwrite it"
    raise ProblemError("", "--vehicle" if f.shared else "--out", str(f.path), what)


def _write(path: Path, text: str, force: bool) -> None:
    """Write ``text`` to ``path`` atomically: a temporary file beside it, flushed, then linked
    into place (fails if a file appeared meanwhile) or, with ``force``, renamed over it."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as exc:
        raise ProblemError(path, "--out", str(path), f"cannot be written ({exc.strerror})"
                           ) from None
    try:
        mask = os.umask(0)
        os.umask(mask)
        os.fchmod(fd, 0o666 & ~mask)
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        if force:
            os.replace(tmp, path)
        else:
            _link(Path(tmp), path)
    except FileExistsError:
        raise ProblemError(path, "--out", str(path), "exists; pass --force to overwrite it"
                           ) from None
    except OSError as exc:
        raise ProblemError(path, "--out", str(path), f"cannot be written ({exc.strerror})"
                           ) from None
    finally:
        Path(tmp).unlink(missing_ok=True)


def _link(tmp: Path, path: Path) -> None:
    """Move ``tmp`` to ``path`` unless ``path`` exists: a hard link fails if it does (a rename
    would replace it); where the file system has no hard links, check, then rename."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise
    except OSError:
        if path.exists() or path.is_symlink():
            raise FileExistsError(str(path)) from None
        os.replace(tmp, path)
