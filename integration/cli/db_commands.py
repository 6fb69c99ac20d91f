"""``knowledge db upgrade`` and ``knowledge db current``: the Working Memory's schema."""

from __future__ import annotations

import argparse

from integration.cli.output import emit


def db(args: argparse.Namespace) -> int:
    """``knowledge db upgrade`` / ``knowledge db current``."""
    from working_memory.engine import (
        current_revision,
        head_revision,
        make_engine,
        resolve_url,
        upgrade_database,
    )

    url = resolve_url(args.db)
    if args.db_command == "upgrade":
        before, after = upgrade_database(url)
        result = {"before": before, "after": after}
    else:
        engine = make_engine(url)
        try:
            result = {"current": current_revision(engine), "head": head_revision()}
        finally:
            engine.dispose()
    if args.json:
        emit(result)
    else:
        print(", ".join(f"{k}: {v}" for k, v in result.items()))
    return 0
