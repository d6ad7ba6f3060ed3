"""Signals, interrupted writes and output paths: real subprocesses, bounded in time.

``ascent evaluate --executor local`` is killed (SIGKILL), terminated (SIGTERM) or interrupted
(SIGINT) while its two workers fly; no worker may outlive it by more than a few seconds, and
SIGTERM/SIGINT end it with one line and exit codes 143/130.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from processes import children  # tests/, on sys.path (beside conftest.py)

from ascent_gym.envs.task.files import (
    check_writable,
    remove_stale_temporaries,
    write_bytes_atomic,
)
from ascent_gym.experiments import cli

ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has ended (its new parent may never reap it here)


def _wait_for(condition, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize(
    "signum,code,line",
    [
        (signal.SIGKILL, -9, None),
        (signal.SIGTERM, 143, "ascent: terminated by signal SIGTERM"),
        (signal.SIGINT, 130, "ascent: interrupted (SIGINT)"),
    ],
    ids=["SIGKILL", "SIGTERM", "SIGINT"],
)
@pytest.mark.slow
def test_local_workers_die_with_the_evaluate_command(tmp_path, signum, code, line):
    out = tmp_path / "out" / "x.json"
    command = [sys.executable, "-m", "ascent_gym.experiments.cli", "evaluate", "mass-law"]
    command += ["--episodes", "200000", "--workers", "2", "--json", str(out)]
    proc = subprocess.Popen(
        command, stderr=subprocess.PIPE, text=True, env=ENV, start_new_session=True
    )
    workers = []
    try:
        assert _wait_for(lambda: len(children(proc.pid)) >= 2, 60), "no workers started"
        workers = children(proc.pid)
        time.sleep(0.5)  # let them fly
        if signum == signal.SIGINT:  # as Ctrl-C does: to the whole process group
            os.killpg(proc.pid, signum)
        else:
            proc.send_signal(signum)
        assert proc.wait(timeout=30) == code
        assert _wait_for(lambda: not any(_alive(w) for w in workers), 5), (
            f"workers {[w for w in workers if _alive(w)]} outlived their parent"
        )
        stderr = proc.stderr.read()
        if line is not None:
            assert stderr.splitlines() == [stderr.strip()] and stderr.startswith(line), stderr
            assert "Traceback" not in stderr
        assert not out.exists()  # the run did not finish: nothing claims to be its results
    finally:
        proc.kill()
        proc.wait(timeout=10)
        for w in workers:  # never leave a worker behind, even when the test fails
            if _alive(w):
                os.kill(w, signal.SIGKILL)


def test_a_write_killed_midway_leaves_a_temporary_file_that_is_ignored_then_removed(tmp_path):
    target = tmp_path / "r.json"
    code = textwrap.dedent(
        f"""
        import os, time
        from ascent_gym.envs.task import files as atomic
        os.fsync = lambda fd: (print("writing", flush=True), time.sleep(60))
        atomic.write_bytes_atomic({str(target)!r}, b"{{}}")
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        proc.kill()
        proc.wait(timeout=10)
    finally:
        proc.kill()
    stale = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert len(stale) == 1 and f"-{proc.pid}." in stale[0].name and not target.exists()
    assert list(tmp_path.glob("*.json")) == []  # what every reader lists: ignored
    # a live writer's temporary file (our parent here) is kept; the dead writer's is removed
    live = tmp_path / stale[0].name.replace(f"-{proc.pid}.", f"-{os.getppid()}.")
    live.write_bytes(b"")
    write_bytes_atomic(target, b"{}")
    assert target.read_bytes() == b"{}"
    assert not stale[0].exists() and live.exists()
    assert remove_stale_temporaries(target) == []


def test_sigterm_during_a_write_removes_its_temporary_file(tmp_path):
    target = tmp_path / "r.json"
    code = textwrap.dedent(
        f"""
        import os, signal, time
        from ascent_gym.envs.task import files as atomic
        from ascent_gym.experiments import cli
        from ascent_gym.experiments.evaluation.executors import Terminated, raise_terminated
        signal.signal(signal.SIGTERM, raise_terminated)
        os.fsync = lambda fd: (print("writing", flush=True), time.sleep(60))
        try:
            atomic.write_bytes_atomic({str(target)!r}, b"{{}}")
        except Terminated:
            print("terminated", flush=True)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        proc.terminate()
        assert proc.stdout.readline().strip() == "terminated"
        assert proc.wait(timeout=10) == 0
    finally:
        proc.kill()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "where",
    ["/proc/ascent-results.json", "DIR", "FILE/sub/r.json", "/dev/null/r.json"],
)
def test_an_unwritable_output_fails_before_the_run(tmp_path, capsys, monkeypatch, where):
    (tmp_path / "FILE").write_text("")
    path = where.replace("DIR", str(tmp_path)).replace("FILE", str(tmp_path / "FILE"))
    flown = []
    monkeypatch.setattr(
        "ascent_gym.experiments.evaluation.protocol.evaluate", lambda *a, **k: flown.append(1)
    )
    started = time.perf_counter()
    assert cli.main(["evaluate", "mass-law", "--episodes", "5", "--json", path]) == 1
    assert time.perf_counter() - started < 5.0 and not flown
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "results file" in err and path in err, err


def test_check_writable_accepts_a_folder_yet_to_be_made_and_leaves_nothing(tmp_path):
    assert check_writable(tmp_path / "a" / "b" / "r.json") == tmp_path / "a" / "b" / "r.json"
    assert list(tmp_path.iterdir()) == []
    for option in (["--json", "/proc/x.json"], ["--plot", "/proc/x.png"]):
        assert cli.main(["target", "falcon9-leo200", *option]) == 1
