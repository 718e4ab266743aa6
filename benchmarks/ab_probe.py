"""One lockstep ``swarm run`` measured in whichever tree is first on ``PYTHONPATH``: the probe of
:mod:`benchmarks.bench_ab`, which runs it in the reference tree and in this one, alternately.

It uses only what both trees have (``benchmarks.process_watch.launch``,
``benchmarks.runtime_layouts.scenario_for``, ``swarm.run.launcher.RunOptions``) and prints one
JSON object on its last line (both trees plain, no TLS, whatever their default): steps/s,
startup, message counts, exit code, the CPU per step of each process from /proc
(:class:`benchmarks.process_watch.CpuWatch`) and the peak RSS of this process's children.

Run as a script (``python benchmarks/ab_probe.py N STEPS CONTROLLER PER_PROCESS``) so that the
``benchmarks`` and ``swarm`` packages come from ``PYTHONPATH``, not from this file's tree.
"""

from __future__ import annotations

import json
import resource
import sys
import tempfile
import uuid
from pathlib import Path


def main(argv: list[str]) -> int:
    from benchmarks.process_watch import launch
    from benchmarks.runtime_layouts import scenario_for
    from swarm.results.strict_json import to_builtins
    from swarm.run.launcher import RunOptions

    agents, steps, controller, per_process = int(argv[0]), int(argv[1]), argv[2], int(argv[3])
    # Both trees plain, without TLS or access control, which every tree has (a tree from
    # before the secure default, or before pinned sessions, would otherwise run plain against
    # this one over TLS, or with the pins' access control).
    fields = RunOptions.__dataclass_fields__
    plain = {flag: False for flag in ("secure", "pin_sessions") if flag in fields}
    scenario = scenario_for(agents, steps=steps, controller=controller)
    with tempfile.TemporaryDirectory(prefix="ab-probe-") as tmp:
        out = Path(tmp) / "run.mcap"
        options = RunOptions(
            time_mode="lockstep",
            agents_per_process=per_process or None,
            startup_timeout_s=180.0,
            run_id=f"ab-{uuid.uuid4().hex[:8]}",
            **plain,
        )
        launched = launch(scenario, out=out, options=options, label=f"N={agents} {controller}")
        summary = launched.summary
        row = {
            "agents": agents,
            "steps": None if summary is None else summary.steps,
            "steps_per_s": None if summary is None else summary.steps_per_s,
            "startup_s": None if summary is None else summary.startup_s,
            "wall_time_s": launched.wall_time_s,
            "messages": to_builtins(launched.messages),
            "exit_code": launched.exit_code,
            "cpu_ms_per_step": launched.cpu,
            "children_max_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
        }
    print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
