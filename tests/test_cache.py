"""`casadi-shock cache`: it shows the cache folder (or that there is none), the compiler, this
version's libraries and other versions', and each background compile's state (running with its
progress, compiled, failed with its reason, abandoned); --json says the same in one object;
--clear removes this package's libraries, markers and scratch folders and nothing else, and
refuses while a compile runs unless --force."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from casadi_shock.cli import cache as command
from casadi_shock.cli import main
from casadi_shock.numerics import cache_contents as contents
from casadi_shock.numerics import compiled as cache
from casadi_shock.numerics import libraries

#: The files of other programs that a cache folder may hold, which clearing keeps.
OTHERS = ("libmine.so", "notes.txt", "scratch-notes.txt", "autocompile.txt")


@pytest.fixture
def ended() -> int:
    """The id of a process that has ended (and been waited for)."""
    process = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True)
    return int(process.stdout)


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A cache folder of this test's, a compiler found, background compiles on."""
    monkeypatch.setenv(cache.FOLDER_VARIABLE, str(tmp_path))
    monkeypatch.setenv("CC", sys.executable)  # any program on the PATH
    monkeypatch.delenv("CASADI_SHOCK_AUTOCOMPILE", raising=False)
    monkeypatch.delenv(libraries.JOBS_VARIABLE, raising=False)
    return tmp_path


def library(folder: Path, name: str, size: int, digest: str | None = None) -> Path:
    path = folder / f"{digest or cache.source_digest()}-{name}-{'a' * 16}-{'b' * 16}.so"
    path.write_bytes(b"x" * size)
    return path


def marker(folder: Path, text: str, wanted: str, digest: str | None = None, age: float = 0.0) -> Path:
    path = folder / f"{contents.MARKER}{digest or cache.source_digest()}-{wanted * 16}"
    path.write_text(text)
    if age:
        past = path.stat().st_mtime - age
        os.utime(path, (past, past))
    return path


@pytest.fixture
def filled(folder, ended):
    """Two libraries of this version, one of another; a marker of every state; scratch; and
    files of other programs."""
    library(folder, "guess", 3000)
    library(folder, "filling_time", 2000)
    library(folder, "guess", 500, digest="0" * 16)
    running = f"{contents.RUNNING}{os.getpid()}\n"
    marker(folder, f"{running}3 of 18 Functions compiled\n", "1")
    marker(folder, running, "2")
    marker(folder, contents.DONE, "3")
    marker(folder, "RuntimeError: cc failed on guess: fatal: out of memory\n", "4")
    marker(folder, f"{contents.RUNNING}{ended}\n", "5")
    marker(folder, "", "6", age=2 * contents.STARTING)
    marker(folder, "", "7")
    marker(folder, contents.DONE, "8", digest="0" * 16)
    (folder / f".{contents.MARKER}{cache.source_digest()}-{'1' * 16}.123.part").write_text("being written")
    (folder / (cache.SCRATCH + "abc")).mkdir()
    (folder / (cache.SCRATCH + "abc") / "function.c").write_text("int f;")
    for name in OTHERS:
        (folder / name).write_text("another program's")
    (folder / "mine").mkdir()
    return folder


def states(report: dict) -> dict[str, dict]:
    return {state["marker"].rsplit("-", 1)[1][0]: state for state in report["compiles"]}


def test_the_report_counts_libraries_by_version_and_says_each_compiles_state(filled):
    report = contents.cache_report()
    assert report["folder"] == str(filled) and report["exists"] and report["compiler"] == sys.executable
    assert report["libraries"] == {"count": 2, "size": 5000} and report["stale"] == {"count": 1, "size": 500}
    assert report["scratch"] == 1 and report["units"]["size"] == "B"
    found = states(report)
    assert sorted(found) == list("12345678")  # the file being written is not a marker
    assert {key: state["state"] for key, state in found.items()} == {
        "1": "running",
        "2": "running",
        "3": "compiled",
        "4": "failed",
        "5": "abandoned",
        "6": "abandoned",
        "7": "starting",
        "8": "compiled",
    }
    assert found["1"]["pid"] == os.getpid() and (found["1"]["done"], found["1"]["total"]) == (3, 18)
    assert found["1"]["progress"] == "3 of 18 Functions compiled" and found["2"]["progress"] is None
    assert found["4"]["reason"] == "RuntimeError: cc failed on guess: fatal: out of memory"
    assert [key for key, state in found.items() if not state["current"]] == ["8"]


def test_the_command_shows_it_for_a_reader(filled, ended, capsys):
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert f"cache folder:   {filled}\n" in out and sys.executable in out
    assert "2 libraries, 5.0 kB" in out and "1 library, 500 B" in out
    assert "on, niced +10, 1 compiler at once" in out
    lines = {
        line.split(contents.MARKER)[1].split("-")[1][0]: line
        for line in out.splitlines()
        if contents.MARKER in line
    }
    assert f"running (process {os.getpid()}): 3 of 18 Functions compiled" in lines["1"]
    assert "running" in lines["2"] and "compiled" in lines["3"] and "starting" in lines["7"]
    assert "failed: RuntimeError: cc failed on guess: fatal: out of memory" in lines["4"]
    assert f"abandoned (its process {ended} is gone)" in lines["5"] and "abandoned" in lines["6"]
    assert "another version's" in lines["8"]


def test_the_command_prints_the_same_as_one_json_object(filled, capsys):
    assert main(["cache", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (
        report["libraries"] == {"count": 2, "size": 5000}
        and {"size": "B", "age": "s"}.items() <= report["units"].items()
    )
    assert states(report)["1"]["done"] == 3 and report["background"] == {
        "on": True,
        "jobs": 1,
        "niceness": 10,
    }


@pytest.mark.parametrize("jobs, said", [("4", "4 compilers at once"), ("nonsense", "1 compiler at once")])
def test_the_command_says_how_many_compilers_run_in_the_background(folder, monkeypatch, capsys, jobs, said):
    monkeypatch.setenv(libraries.JOBS_VARIABLE, jobs)
    assert main(["cache"]) == 0 and said in capsys.readouterr().out


def test_the_command_says_where_there_is_no_cache_compiler_folder_or_compile(folder, monkeypatch, capsys):
    monkeypatch.setenv("CASADI_SHOCK_AUTOCOMPILE", "off")
    monkeypatch.setenv("CC", str(folder / "no-such-compiler"))
    monkeypatch.setattr(cache, "COMPILERS", ())
    monkeypatch.setenv(cache.FOLDER_VARIABLE, str(folder / "new"))
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert "(not made yet)" in out and "none found" in out and "background:     off" in out
    assert "compiles:       none" in out and "0 libraries, 0 B" in out
    monkeypatch.setenv(cache.FOLDER_VARIABLE, "off")
    assert main(["cache"]) == 0 and "the cache is off" in capsys.readouterr().out
    assert main(["cache", "--json"]) == 0 and json.loads(capsys.readouterr().out)["folder"] is None
    assert main(["cache", "--clear"]) == 0 and "nothing to clear" in capsys.readouterr().out


def clear_running(filled: Path) -> None:
    """The running and starting markers made into a compiled one's."""
    for path in filled.glob(contents.MARKER + "*"):
        if path.read_text().startswith(contents.RUNNING) or not path.read_text():
            path.write_text(contents.DONE)


def test_clearing_removes_this_packages_files_and_nothing_else(filled, capsys):
    clear_running(filled)
    assert main(["cache", "--clear"]) == 0
    out = capsys.readouterr().out.strip()
    assert out == (
        f"removed from {filled}: 3 libraries (5.5 kB), 9 compile markers, 1 scratch folder"
    )  # the file being written, with the markers
    assert sorted(path.name for path in filled.iterdir()) == sorted([*OTHERS, "mine"])
    assert main(["cache", "--clear"]) == 0
    assert "0 libraries (0 B), 0 compile markers, 0 scratch folders" in capsys.readouterr().out


def test_clearing_says_in_json_what_it_removed(filled, capsys):
    clear_running(filled)
    names = sorted(path.name for path in filled.iterdir() if path.name not in (*OTHERS, "mine"))
    assert main(["cache", "--clear", "--json"]) == 0
    said = json.loads(capsys.readouterr().out)
    assert sorted(said["removed"]) == names and said["size"] == 5500 and said["units"] == {"size": "B"}


@pytest.mark.parametrize("kind", ["running", "starting"])
def test_clearing_is_refused_in_one_line_while_a_compile_runs_unless_forced(folder, capsys, kind):
    library(folder, "guess", 10)
    running = marker(folder, f"{contents.RUNNING}{os.getpid()}\n" if kind == "running" else "", "1")
    before = sorted(folder.iterdir())
    assert main(["cache", "--clear"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "a background compile is running" in err and "--force" in err
    assert (f"process {os.getpid()}" in err) == (kind == "running")
    assert sorted(folder.iterdir()) == before
    assert main(["cache", "--clear", "--force"]) == 0
    out = capsys.readouterr().out
    assert "1 library" in out and not running.exists() and list(folder.iterdir()) == []
    assert (f"process {os.getpid()} was compiling" in out) == (kind == "running")


def test_force_alone_is_refused_in_one_line(folder, capsys):
    assert main(["cache", "--force"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--force is for --clear" in err


def test_a_file_that_cannot_be_removed_is_said_in_one_line(folder, monkeypatch, capsys):
    library(folder, "guess", 10)

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "unlink", refused)
    assert main(["cache", "--clear"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "cannot remove" in err and "Permission denied" in err


def test_clearing_from_several_threads_at_once_removes_each_file_once(folder):
    made = {library(folder, f"f{k}", 10) for k in range(40)}
    made |= {marker(folder, contents.DONE, f"{k:x}") for k in range(16)}
    removed, errors, start = [], [], threading.Barrier(4)

    def clear():
        start.wait()
        try:
            removed.extend(contents.clear_cache())
        except Exception as error:  # collected: the assertion below names it
            errors.append(error)

    threads = [threading.Thread(target=clear) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == [] and sorted(removed) == sorted(made) and list(folder.iterdir()) == []


def test_every_option_has_help_and_the_command_has_examples():
    commands = argparse.ArgumentParser().add_subparsers()
    parser = command.add_parser(commands)
    assert parser.formatter_class is argparse.RawDescriptionHelpFormatter
    assert "examples:" in parser.epilog and "casadi-shock cache --clear" in parser.epilog
    assert all(action.help for action in parser._actions)
    assert {option for action in parser._actions for option in action.option_strings} >= {
        "--json",
        "--clear",
        "--force",
    }
