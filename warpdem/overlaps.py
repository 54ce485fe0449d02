"""Overlaps of the particles a scene places itself, checked before a run starts.

Two spheres of different bodies that start deep inside each other (or a sphere deep inside a wall)
store elastic energy that throws the bodies apart at speeds no experiment has. :func:`initial_contacts`
finds, per world, the deepest initial overlap (as a fraction of the smaller radius) and the
Hertz elastic energy stored in all initial contacts (``8/15 E* sqrt(R*) delta^(5/2)`` per contact, J),
which the energy check counts as given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["InitialContacts", "initial_contacts", "touching_pairs"]


@dataclass(frozen=True)
class InitialContacts:
    """One world's initial contacts: the deepest overlap ``depth`` (fraction of the smaller radius) and
    where (``where``: "bodies i and j" or "body i and wall k", indices within the world), and the
    stored ``elastic_energy`` (J)."""

    depth: float
    where: str
    elastic_energy: float


def _hertz_energy(e_star, r_star, delta) -> np.ndarray:
    return 8.0 / 15.0 * e_star * np.sqrt(r_star) * delta ** 2.5


def touching_pairs(x: np.ndarray, r: np.ndarray, body: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The touching pairs among spheres at ``x`` (m) of radii ``r`` (m) that belong to different bodies
    (``body``: each sphere's body): their indices ``i < j`` and overlaps ``delta`` > 0 (m)."""
    none = np.zeros(0, dtype=np.int64)
    if len(x) < 2:
        return none, none, np.zeros(0)
    pairs = cKDTree(x).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if not len(pairs):
        return none, none, np.zeros(0)
    i, j = pairs[:, 0], pairs[:, 1]
    other = body[i] != body[j]
    i, j = i[other], j[other]
    delta = r[i] + r[j] - np.linalg.norm(x[i] - x[j], axis=1)
    touch = delta > 0.0
    return i[touch], j[touch], delta[touch]


def initial_contacts(model) -> list[InitialContacts]:
    """The initial contacts of each world of ``model`` (bodies that exist at the start only)."""
    x_all = model.initial_sphere_positions
    r_all = model.sphere_radius_host
    body = model.sphere_body_host
    material = model.sphere_material.numpy()
    active = model.initial_active[body] == 1
    out = []
    for w in range(model.num_worlds):
        s0, s1 = model.world_sphere_start[w], model.world_sphere_start[w + 1]
        idx = np.arange(s0, s1)[active[s0:s1]]
        b0 = model.world_body_start[w]
        e_star = model.pair_e_star_host[w]
        depth, where, energy = 0.0, "", 0.0
        if len(idx) > 1:
            x, r = x_all[idx], r_all[idx]
            i, j, delta = touching_pairs(x, r, body[idx])
            if len(delta):
                ratio = delta / np.minimum(r[i], r[j])
                k = int(np.argmax(ratio))
                depth = float(ratio[k])
                where = f"bodies {body[idx[i[k]]] - b0} and {body[idx[j[k]]] - b0}"
                r_star = r[i] * r[j] / (r[i] + r[j])
                es = e_star[material[idx[i]], material[idx[j]]]
                energy += float(np.sum(_hertz_energy(es, r_star, delta)))
        w0 = model.world_wall_start_host[w]
        for k, spec in enumerate(model.wall_specs[w0:model.world_wall_start_host[w + 1]]):
            if not len(idx):
                break
            x, r = x_all[idx], r_all[idx]
            delta = r - spec.geometry.distance(x, spec.geometry.origin)
            touch = delta > 0.0
            if not np.any(touch):
                continue
            ratio = delta[touch] / r[touch]
            m = int(np.argmax(ratio))
            if ratio[m] > depth:
                depth = float(ratio[m])
                where = f"body {body[idx[touch][m]] - b0} and wall {k}"
            wall_material = model.world_materials[w].index(spec.material)
            es = e_star[material[idx[touch]], wall_material]
            energy += float(np.sum(_hertz_energy(es, r[touch], delta[touch])))
        out.append(InitialContacts(depth, where, energy))
    return out
