"""``python -m eval``: the evaluation command (see eval/evaluate.py)."""

from eval.evaluate import main

main()
