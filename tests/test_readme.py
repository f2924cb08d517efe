"""The README's `pointalign` commands that use the bundled sample data run as shown, in order (later
examples read what earlier ones wrote, as a reader following along would)."""

import re
import shlex

from tests.conftest import REPO, run_process

# The scans unmoved do not overlap: check says so with exit 3 (an unverified transform), never ok.
EXPECTED_EXIT = {"--min-inlier-ratio 0.95": 3, "check sample_data/scan_a.ply sample_data/scan_b.ply --report": 3}
OUTPUT_OPTIONS = ("-t", "--transform-out", "--residuals-out", "--out", "-o", "--output", "--report")


def _commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = line.split(" #")[0].strip()
            if line.startswith("pointalign ") and "sample_data/" in line:
                commands.append(line)
    return commands


def test_readme_commands_run_in_order(tmp_path):
    commands = _commands()
    assert len(commands) >= 20
    failures = []
    for command in commands:
        args = shlex.split(command)[1:]
        for i, arg in enumerate(args):
            if arg.startswith("sample_data/"):
                args[i] = str(REPO / arg)
            elif i > 0 and args[i - 1] in OUTPUT_OPTIONS:
                (tmp_path / arg).unlink(missing_ok=True)  # each example writes its own outputs afresh
        run = run_process(*args, cwd=tmp_path)
        expected = next((code for key, code in EXPECTED_EXIT.items() if key in command), 0)
        if run.code != expected:
            failures.append(f"{command}\n  -> exit {run.code}: {run.err.strip().splitlines()[-1:]}")
    assert not failures, "\n".join(failures)


def test_readme_starts_with_the_two_commands():
    text = (REPO / "README.md").read_text()
    first_block = re.search(r"```sh\n(.*?)```", text, flags=re.S).group(1)
    assert first_block.splitlines()[0].startswith("make demo") and first_block.splitlines()[1].startswith("make test")
