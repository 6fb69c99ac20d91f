"""The ``knowledge plan`` sub-command: move an object in a PyBullet simulation as the memory says.

``knowledge plan OBJECT --scene NAME [--to AREA] [--baseline] [--trace FILE.csv]
[--seed N] [--json] [--db URL] [--gui]`` builds the scene's world (its surfaces,
the object where the memory last saw it, a Franka Panda at the table's edge;
the seed draws the trial's start offset, yaw, mass and friction), asks the
memory how to move the object (:meth:`working_memory.store.WorkingMemory.query`),
executes it (:mod:`integration.sim.planner`; ``--baseline``: without the
memory's handling) and prints one line of what the simulation measured
(``docs/json.md``, "The planner's run"). ``--trace`` writes the object's
simulated trajectory as a CSV observation log (``grasped`` = 1 while the robot
holds or pushes it), which ``knowledge analyze`` reads like a person's. An
unknown scene, object or area is one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from integration.cli.history_commands import open_memory
from integration.cli.output import emit


def run_text(d: dict[str, Any]) -> str:
    """The run as one readable line."""
    pos = ", ".join(f"{v:.3f}" for v in d["final_position"])
    if not d.get("moved", True):
        return (f"{d['scene']} {d['object']} [{d['planner']}]: already in {d['target_area']} "
                f"at {pos}: not moved; "
                f"{'success' if d['success'] else 'failure'} (revision {d['revision']})")
    return (f"{d['scene']} {d['object']} [{d['planner']}]: {d['mode']} to {d['target_area']}, "
            f"limit {d['max_acceleration_limit']:.2f} m/s², rotation "
            f"{'allowed' if d['allow_rotation'] else 'not allowed'}; measured peak "
            f"{d['peak_acceleration']:.2f} m/s², tilt {d['max_tilt_deg']:.1f}°, "
            f"contact {'lost' if d['contact_lost'] else 'kept'}, "
            f"{'dropped' if d['dropped'] else 'not dropped'}, ended at {pos} "
            f"({'in' if d['in_target'] else 'not in'} {d['target_area']}): "
            f"{'success' if d['success'] else 'failure'} (revision {d['revision']})")


def plan(args: argparse.Namespace) -> int:
    """``knowledge plan``: one task in the simulation, one line out."""
    from integration.sim.from_memory import run_trial, setup
    from integration.sim.measurement import write_trace

    with open_memory(args) as memory:
        ps = setup(memory, args.scene, args.object, to_area=args.to)
        hook = None
        if args.gui:
            def hook(world) -> None:
                time.sleep(world.time_step)
        result = run_trial(ps, seed=args.seed, baseline=args.baseline, to_area=args.to,
                           atlas=memory.atlas, gui=args.gui, step_hook=hook)
    if args.trace:
        write_trace(args.trace, result.record, args.object, ps.answer.grasp)
    line = result.to_json_dict(args.scene)
    if args.json:
        emit(line)
    else:
        print(run_text(line))
    return 0
