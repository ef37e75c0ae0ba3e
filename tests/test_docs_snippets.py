"""The runnable Python blocks of docs/bring_your_own_problem.md run and print what the page
says (the blocks that sketch a user's own ``MyProblem`` are not runnable and are skipped)."""
from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

PAGE = Path(__file__).resolve().parents[1] / "docs" / "bring_your_own_problem.md"


def test_the_solver_routes_block_runs_and_prints_what_the_page_says():
    text = PAGE.read_text(encoding="utf-8")
    blocks = [b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "MyProblem" not in b]
    assert blocks, "the page has a runnable Python block"
    said = re.search(r"prints ((?:`[^`]+`(?:, | and )?)+)", text)
    assert said, "the page says what the block prints"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile("\n".join(blocks), str(PAGE), "exec"), {"__name__": "__doc_snippet__"})
    assert out.getvalue().splitlines() == re.findall(r"`([^`]+)`", said.group(1))
