"""The PettingZoo env on S1 against an RL-style libsumo loop over the same platoon (issue 23).

Side by side in one run, median of ``--repeats`` runs of ``--seconds`` each after a warm-up:

* ``pettingzoo S1``: :func:`env_speed.bench_pettingzoo` (every vehicle an agent, fixed actions,
  episode after episode, resets included);
* ``libsumo``: SUMO through libsumo (``pip install -e ".[compare]"``), the loop an RL client
  of SUMO runs: a one-lane road with S1's platoon (its five MVs, at S1's positions and speeds,
  inserted without SUMO's insertion checks), a 0.1 s step; per step 15 queries (each vehicle's
  lane position, speed and acceleration), 5 ``setAcceleration`` calls and one
  ``simulationStep``. No resets: the road is long enough for a run (the simulation is reloaded
  at the start of each run, a few milliseconds inside its time), which favours SUMO.

Both rows are in simulated seconds per wall second (both step 0.1 s); the ratio is PettingZoo
over libsumo (target >= 0.6).

    .venv/bin/python benchmarks/sumo_speed.py [--seconds 1 --repeats 5] [--json P]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import tempfile
import time
from pathlib import Path

from env_speed import _timed, bench_pettingzoo

import merge_marl
from merge_marl.eval.files import write_atomic
from merge_marl.sim import road

#: the road (m): a run of a few seconds at tens of thousands of steps per second covers
#: thousands of simulated seconds at S1's speeds
ROAD_LENGTH = 200_000.0
#: the longest run (s) the road covers: libsumo steps S1's platoon about 120,000 times a second
#: here (12,000 simulated s at about 15 m/s: 180 km); at 2 s the platoon left the road
MAX_SECONDS = 1.0
#: where the platoon starts on it (m): S1's main-road coordinate plus this offset
START = 1_000.0

_NET = """<?xml version="1.0" encoding="UTF-8"?>
<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50">
    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,{L:.2f},0.00"
              origBoundary="0.00,0.00,{L:.2f},0.00" projParameter="!"/>
    <edge id="road" from="a" to="b" priority="1">
        <lane id="road_0" index="0" speed="40.00" length="{L:.2f}"
              shape="0.00,-1.60 {L:.2f},-1.60"/>
    </edge>
    <junction id="a" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes=""
              shape="0.00,0.00 0.00,-3.20"/>
    <junction id="b" type="dead_end" x="{L:.2f}" y="0.00" incLanes="road_0" intLanes=""
              shape="{L:.2f},-3.20 {L:.2f},0.00"/>
</net>
"""


def _platoon() -> list[tuple[str, float, float]]:
    """S1's platoon as ``(id, s, v)``: its MVs at their initial positions and speeds."""
    env = merge_marl.parallel_env("S1")
    env.reset(seed=0)
    w = env.world
    return [(agent, float(w.s[0, i]), float(w.v[0, i]))
            for i, agent in enumerate(env.vehicles) if w.active[0, i] and not w.ramp[0, i]]


def _write_scenario(folder: Path, platoon: list[tuple[str, float, float]]) -> list[str]:
    net = folder / "road.net.xml"
    net.write_text(_NET.format(L=ROAD_LENGTH))
    routes = ['<routes>', f'  <vType id="car" length="{road.VEHICLE_LENGTH}" minGap="2.0" '
              'accel="3.0" decel="6.0" maxSpeed="40"/>', '  <route id="r" edges="road"/>']
    for vid, s, v in sorted(platoon, key=lambda p: p[1]):
        routes.append(f'  <vehicle id="{vid}" type="car" route="r" depart="0" '
                      f'departPos="{START + s:.3f}" departSpeed="{v:.3f}" '
                      'insertionChecks="none"/>')
    routes.append("</routes>")
    rou = folder / "platoon.rou.xml"
    rou.write_text("\n".join(routes))
    return ["sumo", "-n", str(net), "-r", str(rou), "--step-length", str(road.TS),
            "--no-step-log", "true", "--no-warnings", "true", "--collision.action", "none"]


def bench_libsumo(seconds: float, repeats: int) -> dict:
    """The RL-style loop: 15 queries, 5 ``setAcceleration``, one ``simulationStep`` a step."""
    import libsumo

    platoon = _platoon()
    ids = [vid for vid, _, _ in platoon]
    with tempfile.TemporaryDirectory() as tmp:
        cmd = _write_scenario(Path(tmp), platoon)
        libsumo.start(cmd)
        vehicle = libsumo.vehicle

        def run(budget: float) -> int:
            libsumo.load(cmd[1:])  # a fresh platoon for every run (untimed)
            libsumo.simulationStep()  # inserts the five vehicles
            if libsumo.vehicle.getIDCount() != len(ids):
                raise RuntimeError("SUMO did not insert the whole platoon")
            steps, t_end = 0, time.perf_counter() + budget
            while time.perf_counter() < t_end:
                for vid in ids:  # what an RL client reads and commands per vehicle
                    vehicle.getLanePosition(vid)
                    vehicle.getSpeed(vid)
                    vehicle.getAcceleration(vid)
                for vid in ids:
                    vehicle.setAcceleration(vid, 0.0, road.TS)
                libsumo.simulationStep()
                steps += 1
            return steps

        try:
            out = _timed(run, seconds, repeats)
        finally:
            libsumo.close()
    return {**out, "vehicles": len(ids), "sim_s_per_step": road.TS,
            "version": libsumo.__version__ if hasattr(libsumo, "__version__") else "unknown"}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if not 0 < args.seconds <= MAX_SECONDS:
        ap.error(f"--seconds must be in (0, {MAX_SECONDS:g}]: the {ROAD_LENGTH / 1e3:.0f} km "
                 "road covers a run that long; in a longer one the platoon drives off its end")
    if importlib.util.find_spec("libsumo") is None:
        ap.error('libsumo is not installed: pip install -e ".[compare]"')
    rows = {"pettingzoo S1": bench_pettingzoo("S1", args.seconds, args.repeats),
            "libsumo": bench_libsumo(args.seconds, args.repeats)}
    for r in rows.values():
        r["sim_s_per_wall_s"] = r["steps_per_s"] * r["sim_s_per_step"]
    ratio = rows["pettingzoo S1"]["sim_s_per_wall_s"] / rows["libsumo"]["sim_s_per_wall_s"]
    print(f"median of {args.repeats} x {args.seconds:g} s runs")
    print(f"{'env':<16}{'steps/s':>10}{'vehicles':>10}{'sim s/wall s':>14}")
    for name, r in rows.items():
        print(f"{name:<16}{r['steps_per_s']:>10,.0f}{r['vehicles']:>10}"
              f"{r['sim_s_per_wall_s']:>14,.0f}")
    print(f"pettingzoo / libsumo: {ratio:.2f}x (target >= 0.6)")
    result = {"benchmark": "sumo_speed", "version": merge_marl.__version__,
              "seconds": args.seconds, "repeats": args.repeats, "rows": rows,
              "x_libsumo": ratio}
    if args.json:  # atomically: never a half-written result
        write_atomic(args.json, json.dumps(result, indent=2).encode())
    return result


if __name__ == "__main__":
    main()
