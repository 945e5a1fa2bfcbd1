"""pybullet, imported and connected without the banners its C core prints.

pybullet writes ``pybullet build time ...`` to stderr on import and announces a change of
constraint solver on stdout; a CLI whose errors are one line cannot let them through, so
both are written to /dev/null at the file-descriptor level (they bypass ``sys.stdout``).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def silenced() -> Iterator[None]:
    """File descriptors 1 and 2 point at /dev/null inside the block."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


with silenced():
    import pybullet as p


def connect(physics_dt: float | None = None, gravity: bool = False) -> int:
    """A DIRECT client. With ``physics_dt``, ready to step: that time step and the exact
    MLCP (Dantzig) constraint solver, under which velocity motors track their targets under
    load; the default sequential-impulse solver lets the Viper's elbow creep by 4e-4 rad/s
    against gravity whatever its iteration count, a disturbance the servo loop would have to
    fight (a steady image error of about 6e-4 at gain 1)."""
    with silenced():
        client = p.connect(p.DIRECT)
        if physics_dt is not None:
            p.setTimeStep(physics_dt, physicsClientId=client)
            p.setPhysicsEngineParameter(
                constraintSolverType=p.CONSTRAINT_SOLVER_LCP_DANTZIG, physicsClientId=client
            )
        if gravity:
            p.setGravity(0, 0, -9.81, physicsClientId=client)
    return client


__all__ = ["connect", "p", "silenced"]
