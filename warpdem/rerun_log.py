"""A rerun recording of a cylinder-lifting run (imports rerun only when used).

Entities: ``/world/floor`` (box), ``/world/tube`` (cylinder, moved by a per-frame transform),
``/world/stems`` (one capsule per existing stem with its orientation, per frame),
``/metrics/kinetic_energy`` and ``/metrics/tube_height`` (time series), ``/world/profile/sector_k`` and
``/world/fit/sector_k`` (the final surface profile and fitted flank line of each sector),
``/params`` (the parameter set, preset and seed) and ``/result`` (the angle). All on the
``sim_time`` timeline (simulated seconds).
"""

from __future__ import annotations

import numpy as np

from ._quat import quat_rotate

__all__ = ["PileLogger", "capsule_of"]


def capsule_of(shape):
    """(length, radius, start offset along body z) of the capsule around a template elongated along z (m)."""
    z = shape.centers[:, 2]
    rho = np.hypot(shape.centers[:, 0], shape.centers[:, 1]) + shape.radii
    return float(z.max() - z.min()), float(rho.max()), float(z.min())


class PileLogger:
    """Writes one world of a run to ``target`` (an .rrd path, or "spawn" for a viewer)."""

    def __init__(self, target: str, shape, tube_radius: float, tube_height: float, tube_thickness: float,
                 metadata: dict, frame_rate: float):
        import rerun as rr

        self.rr = rr
        self.rec = rr.RecordingStream("warpdem_cylinder_lift")
        if target == "spawn":
            self.rec.spawn()
        else:
            self.rec.save(str(target))
        self.length, self.radius, self.start = capsule_of(shape)
        self.frame_dt = 1.0 / frame_rate
        self.next_frame = 0.0
        rec = self.rec
        rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        reach = 3.0 * (tube_radius + tube_thickness)
        rec.log("/world/floor", rr.Boxes3D(half_sizes=[[reach, reach, 5e-4]], centers=[[0, 0, -5e-4]],
                                           colors=[[120, 120, 130]], fill_mode="solid"), static=True)
        rec.log("/world/tube", rr.Cylinders3D(lengths=[tube_height], radii=[tube_radius + tube_thickness / 2],
                                              centers=[[0, 0, tube_height / 2]], colors=[[170, 180, 200, 90]]),
                static=True)
        rec.log("/params", rr.AnyValues(**{k: (v if isinstance(v, (int, float, str)) else str(v))
                                           for k, v in metadata.items()}), static=True)

    def _time(self, t: float):
        self.rec.set_time("sim_time", duration=float(t))

    def metrics(self, t: float, kinetic_energy: float, tube_height: float) -> None:
        self._time(t)
        self.rec.log("/metrics/kinetic_energy", self.rr.Scalars(kinetic_energy))
        self.rec.log("/metrics/tube_height", self.rr.Scalars(tube_height))

    def wants_frame(self, t: float) -> bool:
        return t + 1e-12 >= self.next_frame

    def frame(self, t: float, state, tube_origin) -> None:
        """Log the existing stems and the tube's pose at ``t``."""
        self.next_frame = t + self.frame_dt
        self._time(t)
        s = state.existing()
        q = s.orientations
        start = s.positions + quat_rotate(q, np.tile([0.0, 0.0, self.start], (len(q), 1)))
        self.rec.log("/world/stems", self.rr.Capsules3D(lengths=np.full(len(q), self.length),
                                                        radii=np.full(len(q), self.radius), translations=start,
                                                        quaternions=q, colors=[[196, 164, 84]]))
        self.rec.log("/world/tube", self.rr.Transform3D(translation=np.asarray(tube_origin, dtype=np.float64)))

    def final(self, t: float, measurement, floor_z: float = 0.0) -> None:
        """Log each sector's profile and fitted flank line in 3-D around the pile axis, and the angle."""
        self._time(t)
        n = len(measurement.profiles)
        c = measurement.center
        for k, (profile, fit) in enumerate(zip(measurement.profiles, measurement.fits)):
            phi = (k + 0.5) * 2.0 * np.pi / n
            u = np.array([np.cos(phi), np.sin(phi)])
            if len(profile):
                pts = np.column_stack([c + np.outer(profile[:, 0], u), profile[:, 1] + floor_z])
                self.rec.log(f"/world/profile/sector_{k}", self.rr.LineStrips3D([pts], colors=[[60, 120, 220]]))
            if fit is not None:
                a, b = fit
                r = np.array([0.0, -a / b if b < 0 else profile[-1, 0]])
                pts = np.column_stack([c + np.outer(r, u), a + b * r + floor_z])
                self.rec.log(f"/world/fit/sector_{k}", self.rr.LineStrips3D([pts], colors=[[220, 60, 60]]))
        self.rec.log("/result", self.rr.AnyValues(angle_deg=float(measurement.angle),
                                                  spread_deg=float(measurement.spread)))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
