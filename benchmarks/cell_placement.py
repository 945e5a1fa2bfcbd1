"""Not a timing: where each robot cell's placement leaves the arm at the robot experiments'
poses. For every cell and experiment B1-B5, the inverse kinematics (from the cell's seed)
of the initial and the desired camera pose, and each one's smallest joint margin (deg, the
nearest joint to its nearest limit) and manipulability: the numbers the cell files'
comments give for their placements (experiments/cells/<name>.toml).

    python benchmarks/cell_placement.py [CELL ...]
"""

from __future__ import annotations

import argparse

import numpy as np

from replicate.experiments import shipped_on
from replicate.geometry import Array, inverse
from replicate.platforms.arm_config import ArmConfig, cells
from replicate.robots import Robot, robot_model


def margin_deg(robot: Robot, q: Array) -> float:
    """The smallest distance (deg) of a joint to either of its limits."""
    limits = robot.joint_limits
    return float(np.degrees(np.minimum(q - limits[:, 0], limits[:, 1] - q).min()))


def placements(cell: str) -> list[tuple[str, str, float, float]]:
    """(experiment, pose, min joint margin in deg, manipulability) at each start and goal."""
    rows = []
    for exp in shipped_on(cell):
        config: ArmConfig = exp.platform_config
        robot = robot_model(config.robot)
        seed = robot.q_seed if config.q_seed is None else config.q_seed
        fMcd = config.fMo.M @ inverse(exp.cdMo.M)
        for what, fMc in (("initial", fMcd @ exp.cdMc.M), ("desired", fMcd)):
            try:
                q = robot.inverse_kinematics(fMc @ inverse(config.true_eMc.M), seed)
            except ValueError as exc:
                rows.append((exp.name, f"{what}: {exc}", float("nan"), float("nan")))
                continue
            rows.append((exp.name, what, margin_deg(robot, q), robot.manipulability(q)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cells", nargs="*", default=cells(), help="cells (default: all)")
    for cell in parser.parse_args().cells:
        rows = placements(cell)
        print(f"\n{cell}: min joint margin {min(r[2] for r in rows):.1f} deg")
        for name, what, margin, w in rows:
            print(f"  {name:12s} {what:8s} margin {margin:6.1f} deg  manipulability {w:.4f}")


if __name__ == "__main__":
    main()
