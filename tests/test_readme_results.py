"""The README's results are the committed reports/tables.md (Table 1 and the ordering test on
test, written by the `tables` stage from metrics/eval.json), and the README stays a guide.

To copy the report's tables into the README after a `dvc repro`:
    python -m tests.test_readme_results --write
"""

from __future__ import annotations

import re
import sys

from model.report_tables import VERDICTS
from tests.import_graph import ROOT

START = "<!-- results: the test tables of reports/tables.md (tests/test_readme_results.py) -->"
END = "<!-- /results -->"


def _tables(text: str, heading: str) -> str:
    """The markdown table right under the first heading starting with ``heading``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(heading))
    table = []
    for line in lines[start + 1:]:
        if line.startswith("|"):
            table.append(line)
        elif table:
            break
    return "\n".join(table)


def report_block() -> str:
    """What the README's results block must hold: Table 1 (test) and the ordering test (test)."""
    report = (ROOT / "reports" / "tables.md").read_text()
    heading = re.search(r"^## Table 1 \(test[^\n]*", report, re.M).group(0)
    return "\n".join([f"**{heading.removeprefix('## ')}**", "", _tables(report, "## Table 1 (test"), "",
                      "**Each method minus GEARS (test), 95 % paired bootstrap interval**", "",
                      _tables(report, "### Ordering test (test)"), "", VERDICTS])


def readme_block(readme: str) -> str:
    return readme.split(START, 1)[1].split(END, 1)[0].strip()


def test_the_readme_results_are_the_committed_report():
    readme = (ROOT / "README.md").read_text()
    assert START in readme and END in readme
    assert readme_block(readme) == report_block()


def test_the_readme_is_a_guide_under_15_kb():
    assert len((ROOT / "README.md").read_bytes()) < 15_000


if __name__ == "__main__" and sys.argv[1:] == ["--write"]:
    path = ROOT / "README.md"
    text = path.read_text()
    head, rest = text.split(START, 1)
    path.write_text(head + START + "\n" + report_block() + "\n" + END + rest.split(END, 1)[1])
    print(f"{path}: results block rewritten from reports/tables.md")
