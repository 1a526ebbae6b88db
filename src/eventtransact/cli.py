"""The ``eventtransact`` console script; every command lives in :mod:`eventtransact.commands`."""

from __future__ import annotations

import sys

from eventtransact.commands import COMMANDS, main, usage

__all__ = ["COMMANDS", "main", "usage"]

if __name__ == "__main__":
    sys.exit(main())
