"""The host's part of a run (templates, mass properties, principal frames, poses) gives the same bits on every
CPU: it calls neither BLAS, whose kernels (and their order of a sum) follow the CPU, nor NumPy's SIMD sine."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import warpdem as wd
from warpdem._exact import (cos_sin, det3, dot3, gram, line_fit, norm, rows_times, solve, symmetric_eigen3,
                            transpose_times)
from warpdem.shapes import union_mass_properties

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# a child process that hashes what the host computes for a run: the stems' mass properties and body frames,
# the model's initial poses, a factory's random poses and a tube's distances
_CHILD = r"""
import hashlib, json, sys
import numpy as np
import warp as wp
wp.config.quiet = True
from warpdem.factory import random_quaternions
from warpdem.model import Model
from warpdem.scenarios.cylinder_lift import build_scene, resolve_parameters, resolve_preset, stem_template
from warpdem.walls import Cylinder

def h(*arrays):
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)).hexdigest()[:16]

out = {}
for name in sys.argv[1:]:
    pr = resolve_preset(name)
    stem = stem_template(pr)
    m = Model([build_scene(pr, resolve_parameters(None), 3, stem)], "cpu")
    out[name] = [h(stem.centers), h(m.sphere_local.numpy(), m.body_inertia.numpy(), m.body_mass.numpy()),
                 h(m.body_q_principal, m.initial["x"], m.initial["q"])]
out["poses"] = h(random_quaternions(np.random.default_rng(7), 4096))
tube = Cylinder(center=(0.01, -0.02, 0.0), axis=(0.3, 0.2, 1.0), radius=0.05, height=0.1)
pts = np.random.default_rng(8).normal(size=(1000, 3)) * 0.05
out["tube"] = h(np.asarray(tube.axis), *tube.distance(pts, tube.origin))
from warpdem.measure import repose_angle
rng = np.random.default_rng(9)
xy = rng.uniform(-0.05, 0.05, size=(3000, 2))
rho = np.hypot(xy[:, 0], xy[:, 1])
keep = rho < 0.05
z = np.maximum(0.03 - np.tan(np.radians(32.0)) * rho[keep], 0.0) + rng.normal(0.0, 5e-4, keep.sum()) + 1e-3
spheres = np.column_stack([xy[keep], z])
radii = np.full(len(spheres), 1e-3)
out["measure"] = [repr(repose_angle(spheres, radii, method=m).angle) for m in ("flank", "silhouette", "cone")]
print(json.dumps(out))
"""


def _host_hashes(env_extra: dict) -> dict:
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""), **env_extra)
    done = subprocess.run([sys.executable, "-c", _CHILD, "tiny", "quick"], env=env, capture_output=True, text=True,
                          timeout=600, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_host_s_part_of_a_run_does_not_depend_on_the_cpu_s_kernels():
    """OpenBLAS's kernel for an older CPU (OPENBLAS_CORETYPE) and NumPy without its AVX2 loops
    (NPY_DISABLE_CPU_FEATURES) give the same templates, body frames, initial poses, factory poses, wall
    distances and the angles of every measurement method to the bit. Before warpdem._exact, the Prescott kernel
    gave other body frames for every preset, and the fits' last digits followed it."""
    ref = _host_hashes({})
    assert _host_hashes({"OPENBLAS_CORETYPE": "Prescott"}) == ref
    assert _host_hashes({"NPY_DISABLE_CPU_FEATURES": "X86_V3 AVX2 FMA3"}) == ref


def _random_symmetric(seed: int, kind: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == 0:
        b = rng.normal(size=(3, 3))
        return b + b.T
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    moments = [[1.0, 1.0, 3.0], [2.0, 5.0, 5.0], [4.0, 4.0, 4.0]][kind - 1]
    a = q @ np.diag(moments) @ q.T
    return 0.5 * (a + a.T)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 3), st.floats(1e-12, 1e12))
def test_symmetric_eigen3_is_an_orthonormal_eigenbasis_in_ascending_order(seed, kind, scale):
    a = _random_symmetric(seed, kind) * scale
    w, v = symmetric_eigen3(a)
    big = max(1.0, float(np.max(np.abs(w)))) if scale >= 1 else float(np.max(np.abs(w)))
    assert np.all(np.diff(w) >= 0.0)
    np.testing.assert_allclose(v.T @ v, np.eye(3), atol=1e-13)
    np.testing.assert_allclose(a @ v, v * w, atol=1e-12 * big)
    np.testing.assert_allclose(w, np.linalg.eigvalsh(a), atol=1e-12 * big)
    for j in range(3):  # each axis's largest component is positive: a function of the matrix alone
        k = int(np.argmax(np.abs(v[:, j])))
        assert v[k, j] > 0.0
    w2, v2 = symmetric_eigen3(a.copy())
    assert w2.tobytes() == w.tobytes() and v2.tobytes() == v.tobytes()


def test_symmetric_eigen3_of_a_diagonal_matrix_keeps_its_axes_and_refuses_bad_input():
    w, v = symmetric_eigen3(np.diag([5.0, 2.0, 2.0]))
    assert w.tolist() == [2.0, 2.0, 5.0]
    assert v.tolist() == [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]  # equal values keep their order
    with pytest.raises(ValueError, match="symmetric"):
        symmetric_eigen3([[1.0, 2.0, 0.0], [2.0 + 1e-15, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="finite 3 x 3"):
        symmetric_eigen3(np.eye(2))
    with pytest.raises(ValueError, match="finite 3 x 3"):
        symmetric_eigen3(np.diag([1.0, np.nan, 1.0]))


def test_the_exact_helpers_agree_with_numpy():
    rng = np.random.default_rng(3)
    p, m, a = rng.normal(size=(50, 3)), rng.normal(size=(3, 3)), rng.normal(size=3)
    np.testing.assert_allclose(rows_times(p, m), p @ m, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(dot3(p, a), p @ a, rtol=1e-14, atol=1e-14)
    assert norm(a) == pytest.approx(np.linalg.norm(a), rel=1e-15)
    assert det3(m) == pytest.approx(np.linalg.det(m), rel=1e-12)
    x = rng.uniform(-10, 10, size=(4, 5))
    c, s = cos_sin(x)
    assert c.shape == s.shape == (4, 5)
    np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=1e-15)
    np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=1e-15)
    xs, ys = rng.uniform(0, 1, 40), rng.normal(size=40)
    a0, b0 = line_fit(xs, ys)
    np.testing.assert_allclose([b0, a0], np.polyfit(xs, ys, 1), rtol=1e-12)
    assert all(math.isnan(v) for v in line_fit(np.ones(5), ys[:5]))  # a vertical line has no slope
    jac = rng.normal(size=(30, 4))
    np.testing.assert_allclose(gram(jac), jac.T @ jac, rtol=1e-13)
    np.testing.assert_allclose(transpose_times(jac, ys[:30]), jac.T @ ys[:30], rtol=1e-12, atol=1e-14)
    mat, rhs = rng.normal(size=(4, 4)), rng.normal(size=4)
    np.testing.assert_allclose(solve(mat, rhs), np.linalg.solve(mat, rhs), rtol=1e-10)
    np.testing.assert_allclose(solve([[0.0, 2.0], [3.0, 0.0]], [4.0, 3.0]), [1.0, 2.0])  # a zero pivot is swapped
    with pytest.raises(ValueError, match="singular"):
        solve([[1.0, 2.0], [2.0, 4.0]], [1.0, 1.0])


def test_union_mass_properties_far_from_the_origin_are_those_at_it_shifted():
    """The lattice sums are exact integers however far the spheres lie (more than 64 bits are needed here): a
    clump 1 km away has the clump's mass and inertia about its centre of mass, and its centre moved by 1 km,
    within the lattice's own error (the lattice, aligned with the origin, meets the moved clump at another phase)."""
    centers = np.array([[0.0, 0.0, 0.0], [1.5e-3, 0.0, 0.0], [0.0, 1.2e-3, 0.8e-3]])
    radii = np.array([1e-3, 8e-4, 6e-4])
    near = union_mass_properties(centers, radii, 1000.0)
    shift = np.array([1000.0, -700.0, 300.0])
    far = union_mass_properties(centers + shift, radii, 1000.0)
    assert far.mass == pytest.approx(near.mass, rel=5e-3)
    np.testing.assert_allclose(far.center_of_mass - shift, near.center_of_mass, atol=1e-5)
    np.testing.assert_allclose(far.inertia, near.inertia, rtol=0, atol=1e-2 * np.max(np.abs(near.inertia)))
    sphere = union_mass_properties([[0.0, 0.0, 0.0]], [1e-3], 1000.0)  # one sphere: the closed forms
    m = 1000.0 * 4.0 / 3.0 * np.pi * 1e-9
    assert sphere.mass == pytest.approx(m, rel=1e-2)
    np.testing.assert_allclose(sphere.inertia, np.eye(3) * 0.4 * m * 1e-6, rtol=2e-2, atol=1e-20)


def test_a_stem_s_body_frame_is_its_principal_frame():
    """The model's body frame of a hollow stem: its moments ascending (the long axis first), equal to the
    eigenvalues of the template's inertia, and its spheres' x spread the stem's length less a sphere."""
    from helpers import ball_scene
    from warpdem.model import Model
    stem = wd.hollow_stem(5.2e-3, 1e-3, 25e-3)
    scene = ball_scene()
    scene.add_particles(stem, "glass", positions=[[0.0, 0.0, 0.1]])
    m = Model([scene], "cpu")
    local = m.sphere_local.numpy()
    _mass, _com, inertia = stem.mass_properties(scene.materials["glass"].density)
    moments = m.body_inertia.numpy()[0]
    assert moments[0] < moments[1] <= moments[2] * (1 + 1e-9)  # the long axis has the smallest moment
    np.testing.assert_allclose(np.linalg.eigvalsh(inertia), moments, rtol=1e-12)
    assert np.ptp(local[:, 0]) == pytest.approx(25e-3 - 1e-3, rel=1e-6)
    assert np.ptp(local[:, 1]) < 5.2e-3 and np.ptp(local[:, 2]) < 5.2e-3
