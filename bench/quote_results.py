#!/usr/bin/env python3
"""Refresh the quoted results in bench/README.md: every block between
`<!-- results/NAME -->` and `<!-- end results -->` becomes a verbatim copy of
bench/results/NAME (run after `python3 bench/run.py`)."""

import re
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent
README = BENCH / "README.md"
BLOCK = re.compile(r"(<!-- results/(\S+) -->\n)(.*?)(<!-- end results -->)", re.S)


def main():
    text = README.read_text()
    missing = []

    def quote(m):
        f = BENCH / "results" / m.group(2)
        if not f.is_file():
            missing.append(str(f))
            return m.group(0)
        return m.group(1) + f.read_text().rstrip("\n") + "\n" + m.group(4)

    new = BLOCK.sub(quote, text)
    if missing:
        sys.exit("no such results file: " + ", ".join(missing))
    README.write_text(new)
    print(f"{README}: {len(BLOCK.findall(text))} blocks quoted")


if __name__ == "__main__":
    main()
