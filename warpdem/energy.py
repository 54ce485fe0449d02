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

from .errors import SimulationError
from .state import body_kinetic_energies

__all__ = ["EnergyBudget"]


class EnergyBudget:
    """The per-world energy check of a batch (host side, float64, J)."""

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
        np.add.at(self.given, self._world[ids], 0.5 * self._mass[ids] * np.sum(v * v, axis=1))

    def energies(self, state) -> tuple[np.ndarray, np.ndarray]:
        """Each world's mechanical energy (kinetic + potential, J) and budget (given + wall work, J)."""
        active = state.body_active.numpy() == 1
        x, v = state.body_x.numpy(), state.body_v.numpy()
        ke = self._kinetic(state.body_q.numpy(), v, state.body_w.numpy())
        pe = -self._mass * np.sum(self._g * (x - self.x_ref), axis=1)
        mech = self._per_world(np.where(active, ke + pe, 0.0))
        return mech, self.given + state.wall_work.numpy()

    def check(self, state, step: int) -> None:
        """SimulationError for the first world holding more energy than it was given (beyond the tolerance)."""
        mech, budget = self.energies(state)
        active = state.body_active.numpy() == 1
        scale = budget + self._per_world(np.where(active, self._lift, 0.0))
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
