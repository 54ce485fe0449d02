"""Energy gain: a world may never hold more mechanical energy than it was given.

Each world's budget is the energy put into it: the kinetic energy of its bodies at the start, the
elastic energy of the contacts it starts with, the kinetic energy of every body a factory creates,
and the work its moving walls do on the spheres (summed on the device, ``State.wall_work``). Its
mechanical energy is the kinetic energy of its bodies plus their gravitational potential energy
relative to where each body started (or was created). Contacts only dissipate (restitution <= 1,
friction, rolling resistance) and elastic energy is never negative, so

    kinetic + potential <= budget

holds for every stable run; a time step too large for the stiffness, or bodies thrown apart by an
overlap, breaks it. :meth:`EnergyBudget.check` raises :class:`~warpdem.SimulationError` naming the
world and the step when a world exceeds its budget by more than ``tolerance`` times (budget + the
potential energy of lifting each of its bodies by the largest sphere radius).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .errors import SimulationError
from .kernels_energy import launch_world_energies
from .state import body_kinetic_energies

__all__ = ["EnergyBudget"]


class EnergyBudget:
    """The per-world energy check of a batch (float64, J): the budgets on the host, each world's energy summed
    on the device (:mod:`warpdem.kernels_energy`), one copy of worlds x 3 numbers a check."""

    def __init__(self, model, initial_elastic: np.ndarray, tolerance: float | None):
        self.model = model
        #: the allowed excess as a fraction (None: the budget is kept, for a checkpoint, but not checked)
        self.tolerance = None if tolerance is None else float(tolerance)
        gravity = model.world_gravity.numpy()
        self._g = gravity[model.body_world.numpy()]  # (B, 3) m/s^2: each body's world gravity
        self._world = model.body_world.numpy()
        self._mass = model.body_mass_host
        active = model.initial_active == 1
        v, w = model.initial["v"], model.initial["w"]
        #: m: where each body's potential energy is counted from (its start, or where it was created)
        self.x_ref = model.initial["x"].copy()
        ke = self._kinetic(model.initial["q"], v, w)
        #: J: the energy put into each world so far (wall work excluded: that is on the device)
        self.given = self._per_world(np.where(active, ke, 0.0)) + np.asarray(initial_elastic, dtype=np.float64)
        self._lift = self._mass * np.linalg.norm(self._g, axis=1) * model.max_radius  # J per body
        d = model.device
        self._world_start_d = wp.array(np.asarray(model.world_body_start, dtype=np.int32), dtype=wp.int32, device=d)
        self._x_ref_d = wp.array(self.x_ref, dtype=wp.vec3d, device=d)
        self._lift_d = wp.array(self._lift, dtype=wp.float64, device=d)
        self._out = wp.zeros((model.num_worlds, 3), dtype=wp.float64, device=d)

    def _kinetic(self, q, v, w) -> np.ndarray:
        return body_kinetic_energies(self._mass, self.model.body_inertia_host, np.asarray(q, dtype=np.float64),
                                     np.asarray(v, dtype=np.float64), np.asarray(w, dtype=np.float64))

    def _per_world(self, per_body: np.ndarray) -> np.ndarray:
        return np.bincount(self._world, weights=per_body, minlength=self.model.num_worlds)

    def created(self, ids, coms, velocities) -> None:
        """Bodies ``ids`` were created at centres of mass ``coms`` (m) with ``velocities`` (m/s), at rest in rotation."""
        ids = np.asarray(ids, dtype=np.int64)
        if len(ids) == 0:
            return
        v = np.asarray(velocities, dtype=np.float64)
        self.x_ref[ids] = coms
        self._x_ref_d.assign(self.x_ref)
        np.add.at(self.given, self._world[ids], 0.5 * self._mass[ids] * np.sum(v * v, axis=1))

    def _sums(self, state) -> np.ndarray:
        """(worlds, 3): each world's kinetic + potential energy, lift allowance and wall work (J), from the device."""
        launch_world_energies(self.model, state, self._world_start_d, self._x_ref_d, self._lift_d, self._out)
        return self._out.numpy().copy()  # on the CPU numpy() is a view of the buffer the next call rewrites

    def energies(self, state) -> tuple[np.ndarray, np.ndarray]:
        """Each world's mechanical energy (kinetic + potential, J) and budget (given + wall work, J)."""
        sums = self._sums(state)
        return sums[:, 0], self.given + sums[:, 2]

    def check(self, state, step: int) -> None:
        """SimulationError for the first world holding more energy than it was given (beyond the tolerance)."""
        sums = self._sums(state)
        mech, budget = sums[:, 0], self.given + sums[:, 2]
        scale = budget + sums[:, 1]
        excess = mech - budget
        bad = np.nonzero(excess > self.tolerance * np.maximum(scale, 0.0))[0]
        if len(bad):
            w = int(bad[0])
            raise SimulationError(w, step, -1, (
                f"energy gain: the world holds {mech[w]:.4g} J of kinetic and potential energy, {excess[w]:.3g} J more "
                f"than the {budget[w]:.4g} J put into it (start, created bodies, wall work): the time step is "
                f"likely too large for the stiffness, or bodies started overlapping"))

    def state_dict(self) -> dict:
        return {"x_ref": self.x_ref.copy(), "given": self.given.copy()}

    def load_state_dict(self, d: dict) -> None:
        self.x_ref[:] = d["x_ref"]
        self.given[:] = d["given"]
        self._x_ref_d.assign(self.x_ref)
