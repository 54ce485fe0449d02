"""Valid objects the entry points need (materials, shapes, scenes, a simulation, a synthetic pile),
made once per process by :func:`fixtures`."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

import warpdem as wd

__all__ = ["fixtures"]


class _Fixtures:
    """Valid objects the entry points need, made once."""

    def __init__(self):
        self.glass = wd.Material(poisson=0.25, shear_modulus=2.0e7, density=2500.0)
        self.steel = wd.Material(poisson=0.30, shear_modulus=7.9e10, density=7800.0)
        self.contact = wd.Interaction(0.5, 0.3, 0.1)
        self.ball = wd.MultiSphere([[0, 0, 0]], [1e-3])
        self.pair = wd.MultiSphere([[0, 0, 0], [1.5e-3, 0, 0]], [1e-3, 1e-3])
        self.box = wd.Box((-0.01, -0.01, 0.01), (0.01, 0.01, 0.03))
        self.tmp = Path(tempfile.mkdtemp(prefix="warpdem-reliability-"))
        self._sim = None
        rng = np.random.default_rng(0)  # a synthetic cone of spheres for repose_angle
        r = np.sqrt(rng.random(400)) * 0.05
        a = rng.uniform(0, 2 * np.pi, 400)
        z = np.maximum(0.0, (0.05 - r) * math.tan(math.radians(30.0)))
        self.pile = np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)
        self.pile_radii = np.full(400, 1e-3)

    def scene(self, particles=True):
        s = wd.Scene(gravity=(0.0, 0.0, -9.81))
        s.add_material("glass", self.glass)
        s.add_material("steel", self.steel)
        s.set_interaction("glass", "glass", self.contact)
        s.set_interaction("glass", "steel", self.contact)
        s.add_wall(wd.Plane(), material="steel")
        if particles:
            s.add_particles(self.ball, "glass", positions=[[0, 0, 0.01]])
        return s

    def factory(self, **kw):
        base = dict(shape=self.ball, material="glass", region=self.box, rate=100.0, count=3)
        return wd.Factory(**{**base, **kw})

    @property
    def sim(self):
        """A simulation of two worlds (one floor each) on the CPU, shared by the method entry points."""
        if self._sim is None:
            self._sim = wd.Simulation([self.scene(), self.scene()], device="cpu")
        return self._sim


_FIX: _Fixtures | None = None


def fixtures() -> _Fixtures:
    """The valid objects, made on the first call (the runner makes them before it forks a child)."""
    global _FIX
    if _FIX is None:
        _FIX = _Fixtures()
    return _FIX
