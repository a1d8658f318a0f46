"""How a solve writes its outputs: under results/, as a whole set, locked, with the user's umask,
never a non-finite number, and no child process or temporary left behind."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from conftest import PROBLEMS, ROOT
from hevopt.cli import main

TWO_MASS = (PROBLEMS / "paper-two-mass.toml").read_text()
VEHICLE = (PROBLEMS / "reference-vehicle.toml").read_text()


def _problem(folder: Path, text: str = TWO_MASS, name: str = "p.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "reference-vehicle.toml").write_text(VEHICLE)
    p = folder / name
    p.write_text(text)
    return p


def _one_line_error(err: str, must: list[str]) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("hevopt: error: "), err
    assert "Traceback" not in err
    for m in must:
        assert m in lines[0], (m, lines[0])
    return lines[0]


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every entry below ``folder`` (hidden ones too) with its bytes (b"<dir>" for folders)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        out[str(p.relative_to(folder))] = b"<dir>" if p.is_dir() else p.read_bytes()
    return out


def _solve_ok(prob: Path, out: Path, *extra: str) -> None:
    assert main(["solve", str(prob), "--out", str(out), "--quiet", *extra]) == 0


def _toml_name(name: str) -> str:
    return json.dumps(name)  # a TOML basic string is a JSON string for these names


# ---------------------------------------------------------------------------------------------
# item 2: the problem's name chooses the folder under results/, never a path

@pytest.mark.parametrize("name, slug", [
    ("../../x", "x"),
    ("/tmp/hevopt-absolute", "tmp-hevopt-absolute"),
    ("a\nb", "a-b"),
    ("two mass/run 1", "two-mass-run-1"),
    ("paper-two-mass", "paper-two-mass"),
])
def test_name_chooses_a_folder_under_results(tmp_path, monkeypatch, name, slug):
    work = tmp_path / "deep" / "work"
    prob = _problem(work / "in", f"name = {_toml_name(name)}\n" + TWO_MASS)
    monkeypatch.chdir(work)
    assert main(["solve", str(prob), "--quiet", "--no-figures"]) == 0
    assert (work / "results" / slug / "result.json").is_file()
    # nothing else anywhere: only results/<slug> beside the input folder
    assert sorted(p.name for p in work.iterdir()) == ["in", "results"]
    assert [p.name for p in (work / "results").iterdir()] == [slug]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep"]
    assert not Path("/tmp/hevopt-absolute").exists()


@pytest.mark.parametrize("name", ["..", ".", "", "\n", "///", "-.-", "x" * 300])
def test_name_that_cannot_be_a_folder_is_rejected(tmp_path, monkeypatch, capsys, name):
    prob = _problem(tmp_path / "in", f"name = {_toml_name(name)}\n" + TWO_MASS)
    monkeypatch.chdir(tmp_path)
    assert main(["solve", str(prob), "--quiet"]) == 2
    _one_line_error(capsys.readouterr().err, ["p.toml", "'name'"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]
    # hevopt validate says the same
    assert main(["validate", str(prob)]) == 2
    _one_line_error(capsys.readouterr().err, ["p.toml", "'name'"])


# ---------------------------------------------------------------------------------------------
# item 4: the output set as a whole

def test_result_json_lists_each_file_with_its_sha256(tmp_path):
    prob = _problem(tmp_path / "in")
    out = tmp_path / "out"
    _solve_ok(prob, out)
    files = sorted(p.name for p in out.iterdir())
    assert files == ["bode_closed.png", "bode_open.png", "result.json"]
    outputs = json.loads((out / "result.json").read_text())["outputs"]
    assert set(outputs) == {"bode_closed.png", "bode_open.png"}  # not its own hash
    for name, digest in outputs.items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest


def _full_disk_after(monkeypatch, n_ok: int) -> None:
    """The output stage's file writer fails with ENOSPC after ``n_ok`` files."""
    import hevopt.outputs as outputs

    real = outputs._write_file
    calls = []

    def writer(path, data):
        calls.append(path)
        if len(calls) > n_ok:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, data)

    monkeypatch.setattr(outputs, "_write_file", writer)


@pytest.mark.parametrize("where", ["figure", "result.json"])
def test_full_disk_keeps_the_old_set_and_leaves_no_temporaries(tmp_path, monkeypatch, capsys,
                                                               where):
    prob = _problem(tmp_path / "in")
    out = tmp_path / "results" / "out"
    figures = () if where == "figure" else ("--no-figures",)
    _solve_ok(prob, out, *figures)
    before = _snapshot(tmp_path / "results")
    if where == "figure":
        from matplotlib.figure import Figure

        def savefig(self, *a, **k):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        monkeypatch.setattr(Figure, "savefig", savefig)
    else:
        _full_disk_after(monkeypatch, 0)
    status = main(["solve", str(prob), "--out", str(out), "--quiet", *figures])
    assert status == 2
    _one_line_error(capsys.readouterr().err, [str(out), "No space left on device"])
    assert _snapshot(tmp_path / "results") == before  # the old set, and nothing beside it


def test_a_folder_where_a_file_goes_is_found_before_solving(tmp_path, monkeypatch, capsys):
    prob = _problem(tmp_path / "in")
    out = tmp_path / "out"
    _solve_ok(prob, out)
    (out / "bode_open.png").unlink()
    (out / "bode_open.png").mkdir()
    before = _snapshot(tmp_path / "out")
    import hevopt.kinds.analysis as analysis

    monkeypatch.setattr(analysis, "solve", _must_not_solve)
    assert main(["solve", str(prob), "--out", str(out), "--quiet"]) == 2
    _one_line_error(capsys.readouterr().err, [str(out), "bode_open.png"])
    assert _snapshot(tmp_path / "out") == before


def test_files_of_an_earlier_run_of_another_kind_are_removed_and_named(tmp_path, capsys):
    prob = _problem(tmp_path / "in")
    out = tmp_path / "out"
    out.mkdir()
    (out / "gains.json").write_text("{}")  # as a gain-tuning run leaves them
    (out / "step.png").write_bytes(b"png")
    assert main(["solve", str(prob), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["bode_closed.png", "bode_open.png",
                                                     "result.json"]
    said = capsys.readouterr().out
    assert "gains.json" in said and "step.png" in said and "removed" in said


def test_a_folder_with_other_files_is_not_replaced(tmp_path, monkeypatch, capsys):
    prob = _problem(tmp_path / "in")
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    import hevopt.kinds.analysis as analysis

    monkeypatch.setattr(analysis, "solve", _must_not_solve)
    assert main(["solve", str(prob), "--out", str(out), "--quiet"]) == 2
    _one_line_error(capsys.readouterr().err, [str(out), "notes.txt"])
    assert (out / "notes.txt").read_text() == "mine"


def test_stale_temporaries_of_a_killed_run_are_cleaned(tmp_path):
    prob = _problem(tmp_path / "in")
    res = tmp_path / "results"
    out = res / "out"
    _solve_ok(prob, out, "--no-figures")
    # what SIGKILL leaves: a staged set beside the folder, a zero-byte temporary in it
    (res / ".out.hevopt-new-k1ll3d").mkdir()
    (res / ".out.hevopt-new-k1ll3d" / "result.json").write_text("{}")
    (out / ".result.json.ab12cd.json").write_bytes(b"")
    _solve_ok(prob, out, "--no-figures")
    assert sorted(p.name for p in res.iterdir()) == ["out"]
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]


def test_a_second_concurrent_run_is_refused(tmp_path, capsys):
    prob = _problem(tmp_path / "in")
    out = tmp_path / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from hevopt.outputs import reserve
            with reserve({str(out)!r}):
                print("held", flush=True)
                time.sleep(30)
        """)], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(["solve", str(prob), "--out", str(out), "--quiet"]) == 2
        _one_line_error(capsys.readouterr().err, [str(out), "another hevopt run"])
    finally:
        holder.kill()
        holder.wait()
    _solve_ok(prob, out, "--no-figures")  # the lock dies with its holder


# ---------------------------------------------------------------------------------------------
# item 5: --out checked before solving; a full disk is a one-line error (above)

def _must_not_solve(*a, **k):
    raise AssertionError("solved although --out cannot be written")


def _unwritable(tmp_path: Path) -> Path:
    if os.geteuid() == 0:  # root writes anywhere mode bits forbid; sysfs refuses it files
        if not Path("/sys/kernel").is_dir():
            pytest.skip("root without /sys")
        return Path("/sys/kernel/hevopt-out")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    return ro / "out"


@pytest.mark.parametrize("case", ["file", "under-a-file", "unwritable", "long-name",
                                  "long-path"])
def test_bad_out_is_found_before_solving(tmp_path, monkeypatch, capsys, case):
    prob = _problem(tmp_path / "in")
    if case == "file":
        out = tmp_path / "a-file"
        out.write_text("x")
    elif case == "under-a-file":
        (tmp_path / "a-file").write_text("x")
        out = tmp_path / "a-file" / "out"
    elif case == "unwritable":
        out = _unwritable(tmp_path)
    elif case == "long-name":
        out = tmp_path / ("n" * 250)
    else:
        out = tmp_path.joinpath(*["d" * 200] * 21)
    import hevopt.kinds.analysis as analysis

    monkeypatch.setattr(analysis, "solve", _must_not_solve)
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    assert main(["solve", str(prob), "--out", str(out), "--quiet"]) == 2
    _one_line_error(capsys.readouterr().err, ["--out"])
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before


# ---------------------------------------------------------------------------------------------
# item 6: the user's umask

def test_outputs_follow_the_umask(tmp_path):
    prob = _problem(tmp_path / "in")
    old = os.umask(0o022)
    try:
        _solve_ok(prob, tmp_path / "out")
    finally:
        os.umask(old)
    out = tmp_path / "out"
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    for p in out.iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p.name


def test_single_file_writes_follow_the_umask(tmp_path):
    from hevopt.results import write_json

    old = os.umask(0o027)
    try:
        p = write_json(tmp_path / "x.json", {"a": 1.0})
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o640


# ---------------------------------------------------------------------------------------------
# NaN or inf anywhere in a result: exit 3 with the JSON path, nothing written

@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_result_is_exit_3_naming_the_path(tmp_path, monkeypatch, capsys, bad):
    import dataclasses

    import hevopt.kinds.analysis as analysis

    real = analysis.solve

    def solve(problem, progress=True):
        r = real(problem, progress=progress)
        return dataclasses.replace(r, stats={**r.stats, "sweep": [{"peak_hz": 1.0},
                                                                   {"peak_hz": bad}]})

    monkeypatch.setattr(analysis, "solve", solve)
    prob = _problem(tmp_path / "in")
    out = tmp_path / "out"
    assert main(["solve", str(prob), "--out", str(out), "--quiet"]) == 3
    line = _one_line_error(capsys.readouterr().err, ["stats.sweep[1].peak_hz"])
    assert repr(bad) in line or str(bad) in line
    assert sorted(tmp_path.iterdir()) == [tmp_path / "in"]


def test_write_json_refuses_non_finite_numbers(tmp_path):
    import numpy as np

    from hevopt.errors import NoSolutionError
    from hevopt.results import write_json

    with pytest.raises(NoSolutionError, match=r"a\.b\[2\]"):
        write_json(tmp_path / "x.json", {"a": {"b": np.array([1.0, 2.0, np.nan])}})
    assert list(tmp_path.iterdir()) == []
    write_json(tmp_path / "y.json", {"a": None})  # None ("not available") is fine
    assert json.loads((tmp_path / "y.json").read_text()) == {"a": None}


# ---------------------------------------------------------------------------------------------
# item 7: a sweep's Dask worker never outlives its parent, and leaves no folder

PARENT = textwrap.dedent("""
    import signal, sys, time
    from hevopt.cli import _on_sigterm
    from hevopt.study.execute import _LIVE, Background

    def sleep(context, item):  # a solve that takes long
        time.sleep(60)

    signal.signal(signal.SIGTERM, _on_sigterm)  # as the CLI's solve does
    job = Background(sleep, None, [(0, 0)])
    while not any(live.pids for live in _LIVE.values()):
        time.sleep(0.05)
    print(next(iter(_LIVE.values())).pids[0], flush=True)
    time.sleep(60)
""")


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return state in ("Z", "X")  # a zombie no one has reaped yet does not run


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_sweep_worker_dies_with_its_parent(tmp_path, sig):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True,
                              env=env, cwd=ROOT)
    child = None
    try:
        child = int(parent.stdout.readline())
        time.sleep(0.5)
        assert not _gone(child)
        assert [p.name[:12] for p in tmp.iterdir()] == ["hevopt-dask-"]  # its scratch folder
        parent.send_signal(sig)
        parent.wait(10)
        t0 = time.monotonic()
        while not _gone(child) and time.monotonic() - t0 < 10:
            time.sleep(0.05)
        assert _gone(child)
    finally:
        parent.kill()
        parent.wait()
        if child is not None and not _gone(child):
            os.kill(child, signal.SIGKILL)
    if sig == signal.SIGKILL:  # no handler ran: the next cluster's start removes the folder
        subprocess.run([sys.executable, "-c", "from hevopt.study.execute import _Live; "
                        "_Live().remove()"], env=env, cwd=ROOT, check=True)
    assert list(tmp.iterdir()) == []  # no temporary folder or file left


SOLVE_THEN_HANG = textwrap.dedent("""
    import sys, time
    import hevopt.outputs as outputs
    from hevopt.cli import main

    real = outputs.OutputSet.figure

    def figure(self, name, fig, **k):  # the write takes long: SIGTERM arrives meanwhile
        real(self, name, fig, **k)
        print("staging", flush=True)
        time.sleep(60)

    outputs.OutputSet.figure = figure
    sys.exit(main(sys.argv[1:]))
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals")
def test_sigterm_while_writing_leaves_the_old_set_and_no_temporaries(tmp_path):
    prob = _problem(tmp_path / "in")
    res = tmp_path / "results"
    out = res / "out"
    _solve_ok(prob, out, "--no-figures")
    before = _snapshot(res)
    proc = subprocess.Popen([sys.executable, "-c", SOLVE_THEN_HANG, "solve", str(prob),
                             "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert proc.stdout.readline().strip() == "staging"
        assert any(p.name.startswith(".out.") and p.is_dir() for p in res.iterdir())
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGTERM
    assert _snapshot(res) == before


def test_the_working_folder_is_never_replaced(tmp_path, monkeypatch, capsys):
    prob = _problem(tmp_path / "in")
    monkeypatch.chdir(tmp_path / "in")
    import hevopt.kinds.analysis as analysis

    monkeypatch.setattr(analysis, "solve", _must_not_solve)
    for out in (".", ".."):
        assert main(["solve", str(prob), "--out", out, "--quiet"]) == 2
        _one_line_error(capsys.readouterr().err, ["--out", "working folder"])


def test_without_an_atomic_exchange_two_renames_and_recovery(tmp_path, monkeypatch):
    import hevopt.outputs as outputs

    monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    prob = _problem(tmp_path / "in")
    res = tmp_path / "results"
    out = res / "out"
    (res / "out").mkdir(parents=True)
    (res / "out" / "step.png").write_bytes(b"png")  # an earlier set
    _solve_ok(prob, out, "--no-figures")
    assert sorted(p.name for p in res.iterdir()) == ["out"]
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]
    first = (out / "result.json").read_bytes()
    # killed between the two renames: the old set aside, a staged set, no folder
    out.rename(res / ".out.hevopt-old-abc123")
    (res / ".out.hevopt-new-def456").mkdir()
    (res / ".out.hevopt-new-def456" / "result.json").write_text("{}")
    with outputs.reserve(out):
        assert (out / "result.json").read_bytes() == first
    assert sorted(p.name for p in res.iterdir()) == ["out"]
