"""``python -m highfive.experiments.compare``: the checker comparison (not built yet)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    print("highfive.experiments.compare: not built yet (issue 5)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
