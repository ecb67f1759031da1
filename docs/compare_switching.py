"""Compare the three switching schemes on coupled robots (the table in docs/switching.md).

    python docs/compare_switching.py
"""
import time
from pathlib import Path

from stratplan import load_robot, plan

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
CASES = [("coupled_walker", "reach", {}), ("coupled_walker", "square", {}),
         ("fingers", "reorient", {})]

print("| robot / task | switching | one pass: error | moves | iterated to 1e-6: error | passes | moves | planning s |")
print("|---|---|---|---|---|---|---|---|")
for name, task, kw in CASES:
    robot = load_robot(ROBOTS / f"{name}.yaml")
    for sw in ("blocks", "rapid:2", "rapid:4", "rapid:8", "exact"):
        one = plan(robot, task, switching=sw, iterations=1, **kw)
        t = time.perf_counter()
        full = plan(robot, task, switching=sw, **kw)
        seconds = time.perf_counter() - t
        print(f"| {name} / {task} | {sw} | {one.error:.2e} | {len(one.moves)} | {full.error:.2e} | "
              f"{full.iterations} | {len(full.moves)} | {seconds:.2f} |")
