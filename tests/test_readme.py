"""The README's two commands: they are what CI runs, and the analyze command works as written."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _readme_commands():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## Set up and run", 1)[1].split("\n## ", 1)[0]
    return [b.strip() for b in re.findall(r"```\n(.*?)\n```", section, flags=re.S)]


def test_ci_runs_the_readme_commands_verbatim():
    setup, tests = _readme_commands()[:2]
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert setup in ci, "the README's set-up command is not in .ci/run"
    assert tests in ci, "the README's test command is not in .ci/run"
    assert "pytest" in tests


def test_readme_analyze_command_works(tmp_path):
    setup = _readme_commands()[0]
    analyze = setup.split("&&")[-1].strip()
    argv = shlex.split(analyze)
    assert argv[0] == ".venv/bin/carsway" and argv[1] == "analyze"
    argv[0] = str(Path(sys.executable).with_name("carsway"))
    argv[argv.index("--out") + 1] = str(tmp_path / "original")
    p = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    # the README quotes this output: keep the quoted lines true
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    for line in p.stdout.splitlines()[:-1]:
        assert line in readme, f"README tour is out of date: {line!r}"


def _tour_block(text: str, first: str) -> list[str]:
    """The lines of the README code block whose first command starts with ``first``."""
    for block in re.findall(r"```\n(.*?)\n```", text, flags=re.S):
        if block.startswith("$ " + first):
            return block.splitlines()
    raise AssertionError(f"README has no tour block starting with {first!r}")


def test_readme_fleet_tour_is_real(tmp_path):
    """The fleet tour's commands run as written (paths moved to a temporary folder) and print its lines."""
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    block = _tour_block(readme, ".venv/bin/carsway fleet demo-data")
    carsway = str(Path(sys.executable).with_name("carsway"))
    printed = []
    for line in block:
        if not line.startswith("$ "):
            continue
        argv = shlex.split(line[2:])
        argv[0] = carsway
        p = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=600)
        printed += p.stdout.splitlines()
        codes = p.returncode
    assert codes == 3, "the fleet run with one bad log exits 3 (partial)"
    quoted = [line for line in block if not line.startswith("$ ")]
    assert quoted == printed[-len(quoted):], "README fleet tour is out of date"


def test_readme_formats_list_is_real():
    """The README's `carsway formats` block is what the command prints with the README's install ([all]:
    asammdf and npTDMS, whose readers the list showed without until stop 16)."""
    import importlib.util

    import pytest

    missing = [m for m in ("asammdf", "nptdms") if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed: the README's install (.[all]) lists their readers")
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme.split("`carsway formats` lists the readers", 1)[1]
    block = re.findall(r"```\n(.*?)\n```", section, flags=re.S)[0]
    p = subprocess.run([str(Path(sys.executable).with_name("carsway")), "formats"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert block.splitlines() == p.stdout.splitlines(), "README formats list is out of date"


def test_readme_twin_suite_table_is_the_stored_run():
    """The README's twin-suite table is what benchmarks/twin_suite.py --table makes of the rows it names."""
    import importlib.util

    from carsway.diagnose.twin import score_table

    readme = (REPO / "README.md").read_text(encoding="utf-8")
    pattern = re.search(r"rows `(benchmarks/results/twin-suite-[\w-]+)-\*\.csv`", readme).group(1)
    files = sorted(REPO.glob(pattern + "-*.csv"))
    assert len(files) >= 2, files   # one per process (the sixth run's -c: its last cases, rebuilt from --keep)
    spec = importlib.util.spec_from_file_location("twin_suite", REPO / "benchmarks" / "twin_suite.py")
    suite = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(suite)
    df = suite.read_rows(files)
    table = suite.markdown(score_table(df.to_dict("records")))
    rows = [line for line in table.splitlines() if line.startswith("| ") and not line.startswith("| kind")]
    assert len(rows) == 5
    for line in rows:
        assert line in readme, f"README twin-suite table is out of date: {line!r}"
