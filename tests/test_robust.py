"""Issue 17 outside the sweep: batches, output paths, interruptions, the size guard, bad inputs.

Each test reproduces one of the failures of the issue (items 2, 3, 4, 5, 8, 9) on the
command line: one line and the documented exit code, never a traceback, nothing lost.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
FAST = ["--no-conservatism"]


def run(*args: str, cwd: Path, umask: int | None = None) -> subprocess.CompletedProcess[str]:
    def pre() -> None:
        if umask is not None:
            os.umask(umask)

    return subprocess.run(
        [sys.executable, "-m", "delaysyn.cli", *args], cwd=cwd, capture_output=True, text=True,
        timeout=600, preexec_fn=pre,
    )  # fmt: skip


def one_line(res: subprocess.CompletedProcess[str]) -> str:
    assert "Traceback" not in res.stderr + res.stdout
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    return lines[0]


@pytest.fixture
def work(tmp_path: Path) -> Path:
    for name in ("constant_delay.yaml", "r1_zero.yaml"):
        shutil.copy(PROBLEMS / name, tmp_path / name)
    (tmp_path / "bad.yaml").write_text("delay: {r1: 0.1\n")
    return tmp_path


# item 2 -----------------------------------------------------------------------------------------


def test_a_bad_file_in_a_batch_is_an_error_row_and_the_batch_goes_on(work: Path) -> None:
    res = run("analyse", "constant_delay.yaml", "bad.yaml", "r1_zero.yaml", "-o", "out", *FAST, cwd=work)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert (work / "out" / "constant_delay.json").exists()
    assert (work / "out" / "r1_zero.json").exists()  # the file after the bad one was run
    rows = list(csv.DictReader((work / "out" / "summary.csv").open()))
    assert [r["status"] for r in rows] == ["certified", "error", "certified"]
    assert "invalid YAML" in rows[1]["message"] and rows[1]["file"] == "bad.yaml"


def test_repeated_stems_get_distinct_names(work: Path) -> None:
    for d, name in (("a", "constant_delay.yaml"), ("b", "r1_zero.yaml")):
        (work / d).mkdir()
        shutil.copy(work / name, work / d / "sys.yaml")
    res = run("analyse", "a/sys.yaml", "b/sys.yaml", "-o", "out", *FAST, cwd=work)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in (work / "out").iterdir()) == ["a-sys.json", "b-sys.json", "summary.csv"]
    assert json.loads((work / "out" / "b-sys.json").read_text())["problem"] == "r1_zero"


# items 3 and 5 ----------------------------------------------------------------------------------


def test_a_symbolic_link_is_written_through_and_the_umask_is_respected(work: Path) -> None:
    (work / "real").mkdir()
    (work / "link.json").symlink_to(work / "real" / "r.json")
    res = run("analyse", "constant_delay.yaml", "-o", "link.json", *FAST, cwd=work, umask=0o022)
    assert res.returncode == 0, res.stderr
    assert (work / "link.json").is_symlink()
    target = work / "real" / "r.json"
    assert json.loads(target.read_text())["status"] == "certified"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644


def test_dash_is_json_on_stdout_and_the_table_goes_to_stderr(work: Path) -> None:
    res = run("analyse", "constant_delay.yaml", "-o", "-", *FAST, cwd=work)
    assert res.returncode == 0
    assert json.loads(res.stdout)["status"] == "certified"
    res = run("decompose", "constant_delay.yaml", "-o", "-", cwd=work)
    assert json.loads(res.stdout)["sizes"]["n"] == 2


@pytest.mark.parametrize(
    "command",
    [
        ["analyse", "constant_delay.yaml", *FAST],
        ["synthesise", "constant_delay.yaml", "--iterations", "0", "--starts", "1"],
        ["verify", "constant_delay.yaml", "--points", "2"],
        ["simulate", "constant_delay.yaml", "--t-end", "0.1", "--h", "0.01"],
        ["bound", "constant_delay.yaml", "--budget", "1"],
        ["decompose", "constant_delay.yaml"],
    ],
    ids=lambda c: c[0],
)
def test_special_paths_are_refused_before_the_work(work: Path, command: list[str], monkeypatch) -> None:
    from click.testing import CliRunner

    import delaysyn.problem
    from delaysyn.cli import main

    os.mkfifo(work / "fifo.json")
    (work / "folder").mkdir()
    before = (work / "constant_delay.yaml").read_bytes()
    cases = [
        ("fifo.json", "is a FIFO"),
        ("constant_delay.yaml", "is an input of this command"),
        ("missing/r.json", "does not exist"),
    ]
    if command[0] != "analyse":  # (analyse -o folder is a batch's folder)
        cases.append(("folder", "is a directory"))
    loaded: list[str] = []
    monkeypatch.chdir(work)
    monkeypatch.setattr(delaysyn.problem, "load_problem", lambda path, *a, **k: loaded.append(path))
    for path, said in cases:
        res = run(*command, "-o", path, cwd=work)
        line = one_line(res)
        assert res.returncode == 2 and said in line and "--output" in line, line
        same = CliRunner().invoke(main, [*command, "-o", path])  # in this process, to see the work
        assert same.exit_code == 2 and loaded == [], same.output  # refused before the problem is read
    assert stat.S_ISFIFO(os.stat(work / "fifo.json").st_mode)
    assert (work / "constant_delay.yaml").read_bytes() == before


def test_a_name_that_is_not_utf8_is_written_without_a_traceback(work: Path) -> None:
    name = os.fsdecode(b"out-\xff.json")
    res = subprocess.run(
        [sys.executable, "-m", "delaysyn.cli", "decompose", "constant_delay.yaml", "-o", name],
        cwd=work, capture_output=True, timeout=600,
    )  # fmt: skip
    assert res.returncode == 0 and b"Traceback" not in res.stderr + res.stdout
    assert (os.fsencode(work) + b"/out-\xff.json") in [os.fsencode(p) for p in work.iterdir()]


def test_a_failed_write_is_one_line_exit_1_and_leaves_nothing(work: Path, monkeypatch) -> None:
    from click.testing import CliRunner

    from delaysyn.cli import main

    def full(*args: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    res = CliRunner().invoke(
        main, ["decompose", str(work / "constant_delay.yaml"), "-o", str(work / "d.json")]
    )
    assert res.exit_code == 1 and isinstance(res.exception, SystemExit)  # not an OSError
    assert "No space left on device" in res.output
    assert not [p for p in work.iterdir() if p.name.startswith(".d.json")]
    assert not (work / "d.json").exists()


# item 4 -----------------------------------------------------------------------------------------


def _start(args: list[str], cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "delaysyn.cli", *args], cwd=cwd, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _wait_for(path: Path, seconds: float = 600) -> None:  # (a hang guard, generous under load)
    t0 = time.monotonic()
    while not (path.exists() and path.stat().st_size > 0):
        assert time.monotonic() - t0 < seconds, f"{path} never appeared"
        time.sleep(0.05)


# A plant whose descent does not end on its own: z = x, w and u enter x' without delay, so gamma
# keeps falling as ||K|| grows (each step about 1 s, for 300 steps). The SIGINT is sent once the
# descent has logged two steps, so the run is still searching when it arrives, however loaded.
HIGH_GAIN = """\
delay: {r1: 0.1, r2: 0.5}
system: {A1: [[1]], A2: [['0.5*exp(tau)']], B1: [[1]], D1: [[1]], C1: [[1]]}
supply: {type: l2_gain}
"""


def _wait_for_step(path: Path, step: int, seconds: float = 600) -> None:
    t0 = time.monotonic()
    while not (path.exists() and f"\n{step}," in path.read_text()):
        assert time.monotonic() - t0 < seconds, f"{path} never logged step {step}"
        time.sleep(0.05)


def test_ctrl_c_in_synthesise_keeps_the_iterations_and_the_best_gain(work: Path) -> None:
    (work / "high_gain.yaml").write_text(HIGH_GAIN)
    args = ["synthesise", "high_gain.yaml", "-o", "k.json", "--log", "k.csv", "--iterations", "300",
            "--time-limit", "600"]  # fmt: skip
    proc = _start(args, work)
    _wait_for_step(work / "k.csv", 2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Aborted" not in err
    assert err.strip().splitlines()[-1].startswith("interrupted:")
    rows = list(csv.DictReader((work / "k.csv").open()))
    assert rows and rows[0]["status"] == "start"
    assert any(row["iteration"] == "2" for row in rows)
    kept = json.loads((work / "k.json").read_text())
    assert kept["status"] == "interrupted" and kept["gamma"] > 0 and len(kept["K"][0]) == 1


def test_ctrl_c_in_an_analyse_batch_keeps_the_finished_results(work: Path) -> None:
    shutil.copy(PROBLEMS / "example_4_1.yaml", work)
    proc = _start(["analyse", "constant_delay.yaml", "example_4_1.yaml", "-o", "out"], work)
    _wait_for(work / "out" / "summary.csv")
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=600)
    if proc.returncode == 130:  # (unless the batch had finished)
        assert "Traceback" not in err and "Aborted" not in err
        assert err.strip().splitlines()[-1].startswith("interrupted: 1 of 2 results kept")
    assert (work / "out" / "constant_delay.json").exists()
    assert not [p for p in (work / "out").iterdir() if p.name.endswith(".tmp")]


# item 8 -----------------------------------------------------------------------------------------


def test_a_kernel_with_hundreds_of_terms_is_refused_with_its_size(work: Path) -> None:
    kernel = " + ".join(f"sin({k}*tau)" for k in range(1, 400))
    (work / "sins.yaml").write_text(
        f"delay: {{r1: 0.1, r2: 1}}\nsystem: {{A1: [[-2]], A2: [['{kernel}']]}}\n"
    )
    res = run("analyse", "sins.yaml", *FAST, cwd=work)
    line = one_line(res)
    assert res.returncode == 2 and "399 distinct kernel terms" in line and "GiB" in line


def test_sixty_states_are_refused_with_the_size_of_the_sdp(work: Path) -> None:
    n = 60
    A1 = [[-3.0 if i == j else 0.01 for j in range(n)] for i in range(n)]
    A2 = [["0.1*exp(tau)" if i == j else 0 for j in range(n)] for i in range(n)]
    (work / "n60.yaml").write_text(
        json.dumps({"delay": {"r1": 0.1, "r2": 1}, "system": {"A1": A1, "A2": A2}})
    )
    res = run("analyse", "n60.yaml", *FAST, cwd=work)
    line = one_line(res)
    assert res.returncode == 2 and "unknowns" in line and "LMI (35) of size" in line


def test_max_memory_lowers_the_limit_for_analyse_and_synthesise(work: Path) -> None:
    for cmd in ("analyse", "synthesise"):
        res = run(cmd, "constant_delay.yaml", "--max-memory", "0.00001", *FAST[: cmd == "analyse"], cwd=work)
        assert res.returncode == 2 and "allowed" in one_line(res)


def test_memory_error_is_one_line(work: Path, monkeypatch) -> None:
    from click.testing import CliRunner

    import delaysyn.analysis
    from delaysyn.cli import main

    def boom(*args: object, **kw: object) -> None:
        raise MemoryError

    monkeypatch.setattr(delaysyn.analysis, "decompose", boom)
    res = CliRunner().invoke(main, ["analyse", str(work / "constant_delay.yaml")])
    assert res.exit_code == 2 and "out of memory" in res.output and "Traceback" not in res.output


# item 9 -----------------------------------------------------------------------------------------


def test_an_unknown_solver_is_bad_input_with_the_list(work: Path) -> None:
    res = run("analyse", "constant_delay.yaml", "--solver", "FOO", *FAST, cwd=work)
    line = one_line(res)
    assert res.returncode == 2 and "unknown solver 'FOO'" in line and "IPM" in line and "CLARABEL" in line


def test_a_kernel_beyond_working_precision_says_why(work: Path) -> None:
    shutil.copy(PROBLEMS / "three_state_two_input.yaml", work)
    res = run("decompose", "three_state_two_input.yaml", "--r2", "1e300", cwd=work)
    line = one_line(res)
    assert res.returncode == 2 and "internal" not in line
    assert "system.A2[0][0]" in line and "cannot be represented to working precision" in line


def test_a_delay_too_long_to_simulate_is_one_line(work: Path) -> None:  # (found by the soak)
    (work / "huge.yaml").write_text("delay: {r1: 0, r2: 1e300}\nsystem: {A1: [[-1]]}\n")
    res = run("simulate", "huge.yaml", "--t-end", "0.5", "--h", "0.01", cwd=work)
    line = one_line(res)
    assert res.returncode == 2 and "--h" in line and "steps of h" in line
