"""Run the code blocks of Markdown files against the installed package, as a user would type them.

The rules of tests/docs/test_code_blocks.py: every ```python block is run with this interpreter,
every line of a ```bash block that starts with `pomdp-bench` is run with the installed
`pomdp-bench` command (a `*` expands against the files earlier lines wrote); a block right after
`<!-- no-test -->` is skipped. Everything runs in the current folder. Usage (by .ci/wheel-test):
python run_doc_blocks.py README.md docs/use-with.md
"""

from __future__ import annotations

import glob
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

BLOCK = re.compile(r"(<!-- no-test -->\s*\n)?```(python|bash)\n(.*?)```", re.S)


def main(paths: list[str]) -> None:
    command = shutil.which("pomdp-bench")
    if command is None:
        sys.exit("run_doc_blocks: no pomdp-bench command on PATH; install the package first.")
    for path in paths:
        for i, (skip, lang, body) in enumerate(BLOCK.findall(Path(path).read_text())):
            if skip:
                continue
            start = time.monotonic()
            if lang == "python":
                subprocess.run([sys.executable, "-c", body], check=True, timeout=600)
            else:
                for line in body.splitlines():
                    line = line.strip()
                    if line.startswith("pomdp-bench"):
                        args = [m for a in shlex.split(line) for m in (sorted(glob.glob(a)) if "*" in a else [a])]
                        subprocess.run([command, *args[1:]], check=True, timeout=600, stdout=subprocess.DEVNULL)
            print(f"ok {Path(path).name}#{i} ({lang}, {time.monotonic() - start:.0f} s)", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
