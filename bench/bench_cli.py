"""Start-up cost of the command line: ``knowledge show`` beside its bare imports (issue 7).

Prints, measured in the same run (best of N, wall time of a subprocess, the
two commands taking turns so that both see the same machine):

* ``python -c "import numpy, sqlalchemy, networkx, yaml"``: what ``show`` cannot
  do without;
* ``knowledge show SCENE --db URL`` on a small memory (made first with
  ``knowledge demo``);
* their ratio (goal: at most 2x), and which heavy libraries ``show`` still
  imports (scikit-learn, hmmlearn, matplotlib, pandas, rosbags, scipy, alembic),
  each with the chain of imports that pulled it in (from ``python -X importtime``).

Run: ``python bench/bench_cli.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

#: The imports ``show`` needs whatever it does.
BARE_IMPORTS = "import numpy, sqlalchemy, networkx, yaml"
#: Libraries a command that trains, reads recordings or draws nothing should not import.
HEAVY = ("sklearn", "hmmlearn", "matplotlib", "pandas", "rosbags", "scipy", "alembic")
#: The goal: ``show`` within this factor of the bare imports.
GOAL = 2.0


def knowledge_command() -> list[str]:
    """The ``knowledge`` console script beside this interpreter, else ``python -m integration.cli``."""
    script = Path(sys.executable).with_name("knowledge")
    return [str(script)] if script.exists() else [sys.executable, "-m", "integration.cli"]


def wall_time(argv: Sequence[str], cwd: Path) -> float:
    """Seconds of wall time of one run of ``argv`` (output discarded; a failure raises)."""
    t0 = time.perf_counter()
    subprocess.run(argv, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - t0


def import_chains(argv: Sequence[str], cwd: Path) -> dict[str, list[str]]:
    """For each of :data:`HEAVY` that ``argv`` (a Python command) imports: who imported it.

    Returns
    -------
    dict of str to list of str
        Library -> ``[library module, importer, its importer, ...]`` up to the top-level
        import, one module per library on the way (the outermost).
    """
    proc = subprocess.run([sys.executable, "-X", "importtime", *argv], cwd=cwd, check=True,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    tree = []  # (depth, module) in the order printed: children before their parent
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "[us]" in line:
            continue
        name = line.rsplit("|", 1)[1]
        tree.append(((len(name) - len(name.lstrip())) // 2, name.strip()))
    chains: dict[str, list[str]] = {}
    for i, (depth, name) in enumerate(tree):
        top = name.split(".")[0]
        if top not in HEAVY or top in chains:
            continue
        chain, d = [name], depth
        for later_depth, later in tree[i + 1:]:
            if later_depth < d:
                chain.append(later)
                d = later_depth
        # Of each run of modules of one library keep the outermost: "sklearn.base <- knowledge...".
        chains[top] = [m for m, nxt in zip(chain, [*chain[1:], ""])
                       if m.split(".")[0] not in HEAVY or m.split(".")[0] != nxt.split(".")[0]]
    return chains


def main() -> None:
    """Measure and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs of each command (best counts)")
    args = ap.parse_args()
    knowledge = knowledge_command()
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        folder = Path(tmp)
        url = f"sqlite:///{folder / 'k.db'}"
        subprocess.run([*knowledge, "demo", "--out", str(folder / "demo"), "--db", url, "--json"],
                       cwd=folder, check=True, stdout=subprocess.DEVNULL)
        show = [*knowledge, "show", "tracking-lab", "--db", url]
        bare = [sys.executable, "-c", BARE_IMPORTS]
        times: dict[str, list[float]] = {"bare": [], "show": []}
        for _ in range(args.repeat):
            times["bare"].append(wall_time(bare, folder))
            times["show"].append(wall_time(show, folder))
        chains = import_chains(["-m", "integration.cli", *show[len(knowledge):]], folder)
    best = {k: min(v) for k, v in times.items()}
    ratio = best["show"] / best["bare"]
    print(f"start-up, wall time, best of {args.repeat} (python {sys.version.split()[0]}, "
          f"{os.cpu_count()} CPUs):")
    print(f"  bare imports ({BARE_IMPORTS}): {best['bare']:.3f} s")
    print(f"  {' '.join(['knowledge', *show[len(knowledge):]])}: {best['show']:.3f} s")
    print(f"  ratio: {ratio:.1f}x (goal <= {GOAL:g}x: {'met' if ratio <= GOAL else 'not met'})")
    if chains:
        print("heavy libraries show imports (library <- importer <- ... <- top-level import):")
        for top, chain in chains.items():
            print(f"  {top}: {' <- '.join(chain)}")
    else:
        print(f"show imports none of {', '.join(HEAVY)}")


if __name__ == "__main__":
    main()
