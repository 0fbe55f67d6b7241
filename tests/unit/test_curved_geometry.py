"""Curved 2D walls (boundaries/curved.py): nearest points, local-mirror ghosts, config refusals."""
import math

import numpy as np
import pytest

import sphale.api as sph
from sphale.boundaries import Boundaries
from sphale.boundaries.curved import JOINT, OPEN_END, WallMotion, arc_wall, polyline_wall
from sphale.boundaries.ghosts import make_ghosts
from sphale.particles.arrays import GHOST_WALL, ParticleArrays


def _particles(x, h=0.05):
    pa = ParticleArrays.empty(2, x.shape[1])
    pa.add(x, 0.0, 0.01, 1000.0, 0.0, h)
    return pa


def _brute_nearest(x, pts, chunk=50):
    """The nearest of a dense sampling ``pts`` of the wall, by exhaustive search (in chunks: memory)."""
    q = np.empty_like(x)
    dist = np.empty(x.shape[1])
    for a in range(0, x.shape[1], chunk):
        xs = x[:, a: a + chunk]
        d2 = (xs[0][:, None] - pts[0][None, :]) ** 2 + (xs[1][:, None] - pts[1][None, :]) ** 2
        k = d2.argmin(axis=1)
        q[:, a: a + chunk] = pts[:, k]
        dist[a: a + chunk] = np.sqrt(d2[np.arange(k.size), k])
    return q, dist


def test_arc_nearest_point_matches_brute_force():
    rng = np.random.default_rng(3)
    wall = arc_wall((0.0, 1.0), 1.0, 180.0, 360.0, "inside")
    x = np.stack([rng.uniform(-1.5, 1.5, 1000), rng.uniform(-0.5, 2.0, 1000)])
    r = wall.nearest(x)
    a = np.radians(np.linspace(180.0, 360.0, 200001))
    q, dist = _brute_nearest(x, np.stack([np.cos(a), 1.0 + np.sin(a)]))
    assert np.abs(r[0:2] - q).max() < 2e-5  # the sampling's own spacing: 1.6e-5
    mine = np.hypot(*(x - r[0:2]))
    assert np.all(mine <= dist + 1e-14) and np.all(dist - mine < 1e-7)  # exact: never farther than a sample
    # inside the arc's angles: d > 0 exactly inside the circle, the normal towards the centre, curvature 1/R
    inner = r[5] == 0
    assert inner.sum() > 300 and (r[5] == OPEN_END).sum() > 30
    inside = np.hypot(x[0], x[1] - 1.0) < 1.0
    assert np.array_equal(r[4][inner] > 0, inside[inner])
    np.testing.assert_allclose(r[2:4, inner], (np.array([[0.0], [1.0]]) - r[0:2, inner]), atol=1e-12)
    np.testing.assert_allclose(r[9, inner], 1.0)
    # the convex side: the same points, opposite sign and curvature
    rc = arc_wall((0.0, 1.0), 1.0, 360.0, 180.0, "outside").nearest(x)
    np.testing.assert_allclose(rc[4][inner], -r[4][inner], atol=1e-12)
    np.testing.assert_allclose(rc[9, inner], -1.0)


def test_polyline_nearest_point_and_convex_corner():
    rng = np.random.default_rng(4)
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])  # an L, fluid on the left: inside the corner's fan
    wall = polyline_wall(pts, "right")  # fluid below/right: the corner (1, 0) is convex seen from the fluid
    x = np.stack([rng.uniform(-0.5, 1.5, 1000), rng.uniform(-0.5, 1.5, 1000)])
    r = wall.nearest(x)
    s = np.linspace(0.0, 1.0, 100001)
    dense = np.concatenate([np.stack([s, 0 * s]), np.stack([1 + 0 * s, s])], axis=1)
    q, dist = _brute_nearest(x, dense)
    mine = np.hypot(*(x - r[0:2]))
    assert np.all(mine <= dist + 1e-14) and np.all(dist - mine < 1e-6)
    corner = r[5] == JOINT
    fan = (x[0] > 1.0) & (x[1] < 0.0)
    assert np.array_equal(corner & (r[4] > 0), fan)
    # in the fan, the mirror line is normal to x - corner
    np.testing.assert_allclose(r[2:4, fan] * r[4, fan], x[:, fan] - np.array([[1.0], [0.0]]), atol=1e-12)


@pytest.mark.parametrize("side", ["inside", "outside"])
def test_local_mirror_gives_one_ghost_per_particle_across_its_tangent(side):
    """A concave arc (fluid inside) and a convex one: every particle within the band on the fluid side gets
    exactly one ghost, its mirror across the tangent line at its nearest point (the wall is midway)."""
    rng = np.random.default_rng(5)
    rad = 1.0
    rr = rng.uniform(0.6, 1.0, 2000) if side == "inside" else rng.uniform(1.0, 1.4, 2000)
    phi = rng.uniform(math.radians(200.0), math.radians(340.0), 2000)
    x = np.stack([rr * np.cos(phi), rr * np.sin(phi)])
    pa = _particles(x)
    band = 0.2
    make_ghosts(pa, Boundaries(curved=[arc_wall((0.0, 0.0), rad, 180.0, 360.0, side)]), band)
    g = slice(pa.n_real, pa.n_total)
    src, xg = pa.src[g], pa.x_ref[:, g]
    assert np.all(pa.kind[g] == GHOST_WALL)
    expected = np.flatnonzero(np.abs(rr - rad) < band)
    assert np.array_equal(np.sort(src), expected)  # one ghost each, no double count
    # the ghost lies on the source's ray from the centre, as far beyond the wall as the source is before it
    rg = np.hypot(*xg)
    np.testing.assert_allclose(rg - rad, rad - rr[src], atol=1e-12)
    np.testing.assert_allclose(np.arctan2(xg[1], xg[0]) % (2 * np.pi), phi[src] % (2 * np.pi), atol=1e-9)
    # and its map x_g = A x_s + b is a reflection
    a = pa.ga[:, :, g]
    np.testing.assert_allclose(np.einsum("abn,bn->an", a, x[:, src]) + pa.gb[:, g], xg, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(a.transpose(2, 0, 1)), -1.0)


def test_moving_arc_pose_and_wall_velocity():
    """Translation and rotation with a ramp: the pose integrates the ramped velocity exactly, and the wall
    velocity at a wall point is sdot + omega x (q - c - s)."""
    mo = WallMotion(np.array([0.3, -0.1]), 2.0, np.array([0.0, 0.0]), 0.5)
    wall = arc_wall((0.0, 0.0), 1.0, 180.0, 360.0, "inside", motion=mo)
    # the integral of the ramp: from the pose at two times and the velocity between them (midpoint rule)
    ts = np.linspace(0.0, 1.0, 20001)
    vel = np.array([mo.pose(t)[6] for t in ts])
    s_num = np.concatenate([[0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * np.diff(ts))])
    np.testing.assert_allclose([mo.pose(t)[4] for t in ts[::1000]], s_num[::1000], atol=1e-9)
    t = 0.8
    pose = mo.pose(t)
    th = math.atan2(pose[1], pose[0])
    assert th == pytest.approx(2.0 * (0.5 * 0.5 + 0.3))
    # the bottom of the arc, moved with the body
    x = np.array([[pose[4] + math.sin(th) * 0.9], [pose[5] - math.cos(th) * 0.9]])
    r = wall.nearest(x, t)
    q = r[0:2, 0]
    np.testing.assert_allclose(q, [pose[4] + math.sin(th), pose[5] - math.cos(th)], atol=1e-12)
    np.testing.assert_allclose(r[4, 0], 0.1, atol=1e-12)
    u = np.array([0.3, -0.1]) + 2.0 * np.array([-(q[1] - pose[5]), q[0] - pose[4]])
    np.testing.assert_allclose(r[7:9, 0], u, atol=1e-12)


def test_velocity_table_pose_is_the_exact_integral():
    """A table (t, vx, vy, omega), linear between rows and held after the last: its pose is the
    exact integral (against a fine trapezoid sum of the interpolated velocity), and a one-row table
    is the constant motion of the velocity / omega keys without a ramp."""
    tab = np.array([[0.0, 0.0, 0.0, 0.0], [0.2, 0.5, -0.1, 1.0], [0.5, 0.5, 0.3, -2.0], [0.6, 0.0, 0.0, 0.0]])
    mo = WallMotion(center=np.array([1.0, 2.0]), table=tab)
    ts = np.linspace(0.0, 0.8, 80001)
    v = np.array([mo.pose(t)[6:9] for t in ts[::100]])
    for c in range(3):  # the velocity itself: the table's linear interpolation
        np.testing.assert_allclose(v[:, c], np.interp(ts[::100], tab[:, 0], tab[:, c + 1]), atol=1e-12)
    fine = np.array([np.interp(ts, tab[:, 0], tab[:, c + 1]) for c in range(3)])
    integ = np.concatenate([np.zeros((3, 1)), np.cumsum(0.5 * (fine[:, 1:] + fine[:, :-1]) * np.diff(ts), axis=1)],
                           axis=1)
    for j in (0, 20000, 35000, 50000, 55000, 80000):
        p = mo.pose(ts[j])
        np.testing.assert_allclose(p[4:6], integ[:2, j], atol=1e-9)
        assert math.atan2(p[1], p[0]) == pytest.approx(math.atan2(math.sin(integ[2, j]), math.cos(integ[2, j])),
                                                       abs=1e-9)
    assert mo.moving and mo.max_speed(2.0) == pytest.approx(math.hypot(0.5, 0.3) + 4.0)
    one = WallMotion(center=np.zeros(2), table=np.array([[0.0, 0.3, -0.1, 2.0]]))
    ref = WallMotion(np.array([0.3, -0.1]), 2.0, np.zeros(2), 0.0)
    for t in (0.0, 0.37, 1.5):
        np.testing.assert_allclose(one.pose(t), ref.pose(t), atol=1e-14)


BAD_WALLS = [
    ({"shape": "arc", "center": [0.0, 0.0], "radius": 0.0, "start_angle": 0.0, "end_angle": 90.0}, "walls.0.radius"),
    ({"shape": "arc", "center": [0.0, 0.0], "radius": -1.0, "start_angle": 0.0, "end_angle": 90.0}, "walls.0.radius"),
    ({"shape": "arc", "center": [0.0, 0.0], "radius": 1.0, "start_angle": 30.0, "end_angle": 30.0},
     "walls.0.end_angle"),
    ({"shape": "arc", "center": [0.0, 0.0], "radius": 1.0, "start_angle": 0.0, "end_angle": 400.0},
     "walls.0.end_angle"),
    ({"shape": "arc", "center": [0.0], "radius": 1.0, "start_angle": 0.0, "end_angle": 90.0}, "walls.0.center"),
    ({"shape": "arc", "center": [0.0, 0.0], "radius": 1.0, "start_angle": 0.0, "end_angle": 90.0, "side": "left"},
     "walls.0.side"),
    ({"shape": "polyline", "points": [[0.0, 0.0]]}, "walls.0.points"),
    ({"shape": "polyline", "points": [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]}, "walls.0.points"),
    ({"shape": "polyline", "points": [[0.0, 0.0], [1.0, 0.0]], "name": "2bad"}, "walls.0.name"),
    ({"shape": "polyline", "points": [[0.0, 0.0], [1.0, 0.0]], "velocity": [1.0]}, "walls.0.velocity"),
    ({"shape": "polyline", "points": [[0.0, 0.0], [1.0, 0.0]], "velocity_table": [[0.1, 1.0, 0.0, 0.0]]},
     "walls.0.velocity_table"),
    ({"shape": "polyline", "points": [[0.0, 0.0], [1.0, 0.0]],
      "velocity_table": [[0.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]}, "walls.0.velocity_table"),
    ({"shape": "arc", "center": [0.0, 0.0], "radius": 1.0, "start_angle": 0.0, "end_angle": 90.0, "omega": 1.0,
      "velocity_table": [[0.0, 1.0, 0.0, 0.0]]}, "walls.0.velocity_table"),
    ({"shape": "arc", "center": [0.0, 0.0], "radius": 1.0, "start_angle": 0.0, "end_angle": 90.0,
      "velocity_table": [[0.0, 1.0, 0.0]]}, "walls.0.velocity_table"),
]


@pytest.mark.parametrize("wall,key", BAD_WALLS)
def test_bad_curved_walls_are_refused_with_their_key(wall, key):
    case = {"case": {"template": "generic"}, "fluid": {"c0": 10.0}, "discretisation": {"dx": 0.1},
            "time": {"t_end": 0.1}, "fluid_blocks": [{"min": [0.0, 0.0], "max": [1.0, 1.0]}], "walls": [wall]}
    with pytest.raises(sph.ConfigError) as e:
        _load(case)
    assert e.value.key == key or key in str(e.value), (e.value.key, str(e.value))


def _load(case):
    return sph.load(None, data=case).config


def test_arc_walls_are_2d_only():
    case = {"case": {"template": "generic", "dim": 3}, "fluid": {"c0": 10.0}, "discretisation": {"dx": 0.1},
            "time": {"t_end": 0.1}, "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]}],
            "walls": [{"shape": "arc", "center": [0.0, 0.0, 0.0], "radius": 1.0, "start_angle": 0.0,
                       "end_angle": 90.0}]}
    with pytest.raises(sph.ConfigError, match="2D only"):
        _load(case)
