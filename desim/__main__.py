"""Entry point of ``python -m desim``."""

from __future__ import annotations

from desim.cli.main import main

__all__: list[str] = []

if __name__ == "__main__":
    raise SystemExit(main())
