"""Bit fingerprint of the engine's results on the CPU: the check that a change moved nothing.

    python scripts/fingerprint.py [--only ball,rodstem,batch,tiny,tiny2]

Prints one line per scene. Compare the lines before and after a change: where the arithmetic of
the contact law is unchanged, every line must stay the same to the last bit. Compare lines from one
machine: Warp compiles CPU kernels for the processor it runs on, and another processor may round the
same source otherwise (2026-12-22: another host printed other lines for the same commit;
docs/performance.md, twelfth session). The scenes:

- ``ball``: a spinning ball hits the floor with friction and rolling resistance (3,000 steps; a hash
  of its final centre, orientation, velocity and spin);
- ``rodstem``: a rod of spheres against a hollow stem, both moving and spinning (3,000 steps);
- ``batch``: three rod stacks of different coefficients as worlds of one batch (1,500 steps; a hash
  a world);
- ``tiny``, ``tiny2``: the tiny preset's whole cylinder-lifting test (angle ``repr``, sector angles
  and phase ends; two parameter sets and seeds), and a hash of the final pile's spheres. The pile's hash is the
  run's (the host's arithmetic of a run follows no CPU: warpdem._exact), and so is the angle (tiny's presets
  measure by the flank fit, whose sums are exact too).

The hashes are the first 16 hex digits of SHA-256 over the float64 arrays. They are for comparing
two trees on one machine: another processor or Warp version may round differently. The scenes
come from ``tests/helpers.py``, so run it from a source checkout. About 30 s on two cores.

Tiny mode (about a second):

    python scripts/fingerprint.py --only ball
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import numpy as np

import warpdem as wd

SCENES = ("ball", "rodstem", "batch", "tiny", "tiny2")
TESTS = str(Path(__file__).resolve().parent.parent / "tests")  # the scenes' helpers
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)


def digest(*arrays) -> str:
    """First 16 hex digits of SHA-256 over the arrays' bytes."""
    m = hashlib.sha256()
    for a in arrays:
        m.update(np.ascontiguousarray(a).tobytes())
    return m.hexdigest()[:16]


def _state(sim, world: int = 0) -> str:
    s = sim.state(world)
    return digest(s.centers_of_mass, s.orientations, s.velocities, s.angular_velocities)


def fingerprint(name: str) -> str:
    """The line of scene ``name`` (one of :data:`SCENES`)."""
    from helpers import ball_scene, rod, rod_stack_scene

    if name == "ball":
        sc = ball_scene(restitution=0.5, friction=0.4, rolling=0.1, gravity=(0, 0, -9.81))
        sc.add_particles(wd.MultiSphere([[0, 0, 0]], [5e-3]), "glass", positions=[[0, 0, 0.006]],
                         velocities=[[0.3, 0, -0.5]], angular_velocities=[[0, 40, 5]])
        sim = wd.Simulation(sc, device="cpu")
        sim.step(3000)
        return f"ball {_state(sim)}"
    if name == "rodstem":
        sc = ball_scene(restitution=0.5, friction=0.6, rolling=0.0, gravity=(0, 0, 0))
        stem = wd.hollow_stem(outer_diameter=8e-3, wall_thickness=2e-3, length=16e-3)
        sc.add_particles(rod(5), "glass", positions=[[-0.0085, 0.001, 0.1]], orientations=[[0, 0, np.sin(0.3), np.cos(0.3)]],
                         velocities=[[0.4, 0, 0.05]], angular_velocities=[[0, 0, 20]])
        sc.add_particles(stem, "glass", positions=[[0.0085, 0, 0.1]], velocities=[[-0.3, 0.02, 0]],
                         angular_velocities=[[3, 0, 0]])
        sim = wd.Simulation(sc, device="cpu")
        sim.step(3000)
        return f"rodstem {_state(sim)}"
    if name == "batch":
        scenes = [rod_stack_scene(3, seed=1, restitution=0.3, friction=0.5, rolling=0.05),
                  rod_stack_scene(5, seed=2, restitution=0.6, friction=0.2, rolling=0.10),
                  rod_stack_scene(4, seed=3, restitution=0.5, friction=0.8, rolling=0.00)]
        sim = wd.Simulation(scenes, device="cpu")
        sim.step(1500)
        return f"batch {[_state(sim, w) for w in range(3)]}"
    if name == "tiny":
        r = wd.scenarios.cylinder_lift({"stem_poisson": 0.345}, preset="tiny", seed=0, device="cpu", progress=False)
        return f"tiny {r.angle!r} {r.sector_angles} {[p['end'] for p in r.phases]} pile {_pile(r)}"
    if name == "tiny2":
        r = wd.scenarios.cylinder_lift({"stem_stem_static_friction": 0.5, "stem_poisson": 0.345}, preset="tiny", seed=1,
                                       device="cpu", progress=False)
        return f"tiny2 {r.angle!r} pile {_pile(r)}"
    raise ValueError(f"scene must be one of {', '.join(SCENES)}, got {name!r}")


def _pile(result) -> str:
    """The hash of a cylinder-lifting run's final spheres (positions and radii)."""
    s = result.final_state
    return digest(s.sphere_positions, s.sphere_radii)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default=",".join(SCENES), help=f"comma-separated scenes of {', '.join(SCENES)}")
    args = ap.parse_args(argv)
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in SCENES]
    if unknown or not names:
        raise SystemExit(f"fingerprint: --only takes scenes of {', '.join(SCENES)}, got {args.only!r}")
    import warp as wp
    wp.config.quiet = True
    for name in names:
        print(fingerprint(name), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
