"""Helpers shared by the project's command-line tools."""

from __future__ import annotations

import sys
from typing import NoReturn

EXIT_USAGE = 2  # bad input: reported before any work is done


def config_help(kind: str, what: str) -> str:
    """`--config`'s help: a YAML file or one of the packaged configs of `kind`, by name."""
    from mapf.config import packaged_names

    return f"{what}: a YAML file, or a packaged config by name ({', '.join(packaged_names(kind))}); flags override it"


def fail(message: str) -> NoReturn:
    """Print one clear line to stderr and exit with the usage code."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(EXIT_USAGE)
