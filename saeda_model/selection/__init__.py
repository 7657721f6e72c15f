"""Which windows to label first for a label budget (issue 18 part 3).

    from saeda_model.selection import select_for_budget
    select_for_budget("datasets/floor", 16, run=None, seed=0)   # [{"session_id", "window", "why"}, ...]

strategies.py holds the strategies (numpy in, rows out), rounds.py the pool, the models a
round trains and the rounds driver, budget.py the entry point `saeda label suggest --budget`
calls (`saeda.label_budget` in pyproject.toml). tools/bench_selection.py measures them.
"""

from saeda_model.selection.budget import select_for_budget

__all__ = ["select_for_budget"]
