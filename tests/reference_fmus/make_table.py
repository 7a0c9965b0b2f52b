"""Print (or write into README.md) the tables of what the master hosts, measured on the Reference FMUs.

    .venv/bin/python tests/reference_fmus/make_table.py            # print them
    .venv/bin/python tests/reference_fmus/make_table.py --write    # replace them in README.md

Every number comes from running the Reference FMUs through our master and through FMPy's ``simulate_fmu``
(tests/reference_fmus/refsuite.py); ``tests/reference_fmus/test_reference_fmus.py`` checks that the README
holds exactly what this prints.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]  # refsuite; tests/helpers.py

import refsuite  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="replace the generated tables in README.md")
    args = ap.parse_args()
    folder = refsuite.reference_folder()
    if folder is None:
        print("make_table: the Reference FMUs are not in ../shared/third_party/reference-fmus "
              "(set IQV_REFERENCE_FMUS)", file=sys.stderr)
        return 1
    text = refsuite.tables(refsuite.measure(folder), folder)
    if not args.write:
        print(text)
        return 0
    readme = refsuite.REPO / "README.md"
    old = readme.read_text()
    section = refsuite.readme_section(old)
    if section is None:
        print(f"make_table: {readme} has no '{refsuite.BEGIN}' ... '{refsuite.END}' section", file=sys.stderr)
        return 1
    readme.write_text(old.replace(section, text))
    print(f"{readme}: tables replaced")
    return 0


if __name__ == "__main__":
    sys.exit(main())
