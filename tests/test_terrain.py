"""The heightfield has the gaps / platforms the metadata says, the height scan sees them, waypoints and curriculum."""


import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from tests.conf import group
from envs import terrain as T

# the heightfield grid and its metadata as built (box_exact: the box terrain draws obstacles off the grid)
SMALL = {"terrain": {"num_rows": 3, "num_cols": 2, "border": 1.0, "box_exact": False}}


def env_cfg(**over):
    return OmegaConf.merge(group("env/default"), SMALL, over)


def task_cfg(name):
    return group(f"task/{name}")


@pytest.fixture(scope="module")
def long_jump():
    return T.generate(env_cfg().terrain, task_cfg("long_jump").terrain)


@pytest.fixture(scope="module")
def high_jump():
    return T.generate(env_cfg().terrain, task_cfg("high_jump").terrain)


def test_layout_and_origin(long_jump):
    ter, tc = long_jump, env_cfg().terrain
    ny, nx = ter.heights.shape
    assert nx == round((3 * tc.tile_length + 2 * tc.border) / tc.resolution) + 1
    assert ny == round((2 * tc.tile_width + 2 * tc.border) / tc.resolution) + 1
    assert ter.origin_xy == (-tc.border, -tc.border)
    assert ter.goals.shape == (3, 2, tc.num_obstacles + 2, 2)
    # roughness is light: the start platform stays within the configured amplitude
    x0, y = 0.5, ter.tile_width / 2
    assert abs(ter.height_at(x0, y)) <= max(tc.roughness) + 1e-6


def test_gaps_where_metadata_says(long_jump):
    ter = long_jump
    for i in range(ter.num_rows):
        for j in range(ter.num_cols):
            assert T.TILE_TYPES[ter.tile_type[i, j]] == "gap"
            y = ter.goals[i, j, 0, 1]
            for k in range(ter.obstacle_value.shape[2]):
                xa, xb = ter.obstacle_x[i, j, k]
                w, dep = ter.obstacle_value[i, j, k], ter.obstacle_depth[i, j, k]
                assert xb - xa == pytest.approx(w)
                assert 0.2 <= dep <= 1.0
                mid = ter.height_at((xa + xb) / 2, y)
                assert mid == pytest.approx(-dep, abs=0.03)            # pit floor (+ roughness)
                assert abs(ter.height_at(xa - 0.15, y)) < 0.03           # take-off side
                assert abs(ter.height_at(xb + 0.15, y)) < 0.03           # landing side
                # the waypoint is over the gap
                assert xa <= ter.goals[i, j, k + 1, 0] <= xb
    # width ladder: grows along the tile and over levels, 1.2 m at the top
    v = ter.obstacle_value[:, 0, :].ravel()
    assert np.all(np.diff(v) >= -1e-9) and v.max() == pytest.approx(1.2)


def test_platforms_where_metadata_says(high_jump):
    ter = high_jump
    i, j = 2, 1                                                        # top level
    y = ter.goals[i, j, 0, 1]
    for k in range(ter.obstacle_value.shape[2]):
        xa, xb = ter.obstacle_x[i, j, k]
        h = ter.obstacle_value[i, j, k]
        assert h == pytest.approx(0.7)
        assert ter.height_at((xa + xb) / 2, y) == pytest.approx(h, abs=0.03)
        assert abs(ter.height_at(xa - 0.15, y)) < 0.03
    # edges along x at the box's front and back (the ramp midpoints obstacle_x names), none on the flat middle
    s = T.HeightSampler(ter, "cpu")
    xa, xb = ter.obstacle_x[i, j, 0]
    xy = torch.tensor([[xa - 0.04, y], [xa + 0.04, y], [xb - 0.04, y], [xb + 0.04, y], [(xa + xb) / 2, y]])
    assert s.on_edge(xy).tolist() == [True, True, True, True, False]
    # edges along y: the box's side on the tile boundary with the border (vertex rows r0 - 1 | r0, y = -res / 2)
    i, j = 2, 0
    ye = ter.origin_xy[1] + (round(-ter.origin_xy[1] / ter.resolution) - 0.5) * ter.resolution
    xc = ter.obstacle_x[i, j, 0].mean()
    xy = torch.tensor([[xc, ye - 0.04], [xc, ye + 0.04], [xc, ye - 0.06], [xc, ye + 0.06], [xc, ye + 0.15]])
    assert s.on_edge(xy).tolist() == [True, True, False, False, False]


def test_edge_ramps_mark_the_jump_cell():
    h = np.zeros((5, 20))
    h[:, 10:] = 0.5                                                   # one step between columns 9 and 10
    h[3:, :3] = 0.05                                                  # below the threshold: no edge
    rx, ry = T.edge_ramps(h, 0.1)
    assert rx.shape == (5, 19) and ry.shape == (4, 20)
    assert np.array_equal(np.nonzero(rx.any(0))[0], [9]) and rx[:, 9].all() and not ry.any()


def _gap_edge_points(ter, offsets):
    """(points (n, 2), expected on_edge) for every gap of a long_jump terrain: each realized edge +- each offset."""
    pts = []
    for i in range(ter.num_rows):
        for j in range(ter.num_cols):
            y = ter.goals[i, j, 0, 1]
            for xa, xb in ter.obstacle_x[i, j]:
                if xb - xa < 0.35:                                    # keep the far edge out of reach of inside points
                    continue
                pts += [(e + sgn * d, y) for e in (xa, xb) for d in offsets for sgn in (-1, 1)]
    return torch.tensor(pts, dtype=torch.float32)


def test_on_edge_within_edge_width_of_a_gap_edge(long_jump):
    # paper: a foot is "on an edge" within 5 cm of it, on either side (take-off lip / pit wall)
    s = T.HeightSampler(long_jump, "cpu")
    assert long_jump.edge_width == 0.05
    near, far, farther = (_gap_edge_points(long_jump, [d]) for d in (0.04, 0.06, 0.15))
    assert len(near) >= 40
    assert s.on_edge(near).all()
    assert not s.on_edge(far).any() and not s.on_edge(farther).any()
    # far from any edge: the start platform, the middle of the widest (1.2 m) gaps
    i, j, k = np.unravel_index(np.argmax(long_jump.obstacle_value), long_jump.obstacle_value.shape)
    y = long_jump.goals[i, j, 0, 1]
    xy = torch.tensor([[long_jump.spawn_xy[i, j, 0], y], [long_jump.obstacle_x[i, j, k].mean(), y]])
    assert not s.on_edge(xy).any()


def test_on_edge_band_follows_edge_width():
    ter = T.generate(env_cfg(terrain={"edge_width": 0.12}).terrain, task_cfg("long_jump").terrain)
    s = T.HeightSampler(ter, "cpu")
    assert s.on_edge(_gap_edge_points(ter, [0.04])).all() and s.on_edge(_gap_edge_points(ter, [0.10])).all()
    assert not s.on_edge(_gap_edge_points(ter, [0.14])).any()


def test_gap_metadata_is_the_built_gap(long_jump):
    # the stored width / edges are those of the heightfield (ramp midpoint to ramp midpoint), not the nominal draw
    ter, res = long_jump, long_jump.resolution
    x0, y0 = ter.origin_xy
    for j in range(ter.num_cols):
        r = round((ter.goals[0, j, 0, 1] - y0) / res)
        deep = np.nonzero(ter.heights[r] < -0.1)[0]                   # pit vertices (depth >= 0.2, roughness <= 0.02)
        runs = np.split(deep, np.nonzero(np.diff(deep) > 1)[0] + 1)   # one run of vertices per gap, in x order
        xs = ter.obstacle_x[:, j].reshape(-1, 2)
        assert len(runs) == len(xs)
        for run, (xa, xb), w in zip(runs, xs, ter.obstacle_value[:, j].ravel()):
            assert w == pytest.approx(len(run) * res)
            assert xa == pytest.approx(x0 + (run[0] - 0.5) * res)    # between the last flat and the first deep vertex
            assert xb == pytest.approx(x0 + (run[-1] + 0.5) * res)
            assert ter.ramp_x[r, run[0] - 1] and ter.ramp_x[r, run[-1]]


def test_height_scan_sees_gap_and_platform(long_jump, high_jump):
    cfg = env_cfg()
    pts = T.scan_grid(cfg.scan, "cpu")
    assert pts.shape == (132, 2)
    assert pts[:, 0].min().item() == pytest.approx(-0.45) and pts[:, 0].max().item() == pytest.approx(1.2)
    for ter, sign in ((long_jump, -1.0), (high_jump, 1.0)):
        s = T.HeightSampler(ter, "cpu")
        i, j, k = 2, 0, 0
        xa, xb = ter.obstacle_x[i, j, k]
        y = ter.goals[i, j, 0, 1]
        # base 0.6 m before the obstacle, facing +x: points at x >= 0.6 + margin see it, points behind see flat
        base = torch.tensor([[xa - 0.6, y, 0.3]])
        h = s.scan(base, torch.zeros(1), pts).view(12, 11)
        xs = pts.view(12, 11, 2)[:, 0, 0]
        ahead = (xs > 0.65) & (xs < 0.6 + (xb - xa) - 0.05)
        expect = 0.5 * ter.obstacle_value[i, j, k] if sign > 0 else 0.15      # platform top / pit floor (>= 0.2 deep)
        assert torch.all(sign * h[ahead] > expect)
        assert torch.all(h[xs < 0.5].abs() < 0.03)
        # turned around (yaw = pi) the same base sees flat ground ahead
        h2 = s.scan(base, torch.full((1,), torch.pi), pts).view(12, 11)
        assert torch.all(h2[xs > 0].abs() < 0.03)


def test_bilinear_matches_numpy_vertices(high_jump):
    ter = high_jump
    s = T.HeightSampler(ter, "cpu")
    r, c = 37, 411
    x = ter.origin_xy[0] + c * ter.resolution
    y = ter.origin_xy[1] + r * ter.resolution
    xy = torch.tensor([[x, y], [x + ter.resolution / 2, y]], dtype=torch.float32)
    got = s.heights(xy)
    assert got[0].item() == pytest.approx(float(ter.heights[r, c]), abs=1e-4)
    assert got[1].item() == pytest.approx(float(ter.heights[r, c] + ter.heights[r, c + 1]) / 2, abs=1e-4)


def test_waypoints_ordered_in_tile(long_jump):
    ter = long_jump
    for i in range(ter.num_rows):
        g = ter.goals[i, 0]
        assert np.all(np.diff(g[:, 0]) > 0)
        assert i * ter.tile_length < g[0, 0] and g[-1, 0] < (i + 1) * ter.tile_length
        assert np.all(np.abs(g[:, 1] - ter.tile_width / 2) <= 0.4 + 1e-9)
        assert ter.spawn_xy[i, 0, 0] < g[0, 0]


def test_parkour_mixes_types_and_stairs_return_to_ground():
    cfg = env_cfg(terrain={"num_cols": 10})
    ter = T.generate(cfg.terrain, task_cfg("parkour").terrain)
    names = {T.TILE_TYPES[t] for t in ter.tile_type[0]}
    assert names == {"gap", "platform", "hurdle", "step", "flat"}
    j = [T.TILE_TYPES[t] for t in ter.tile_type[0]].index("step")
    y = ter.tile_width * (j + 0.5)
    top = ter.height_at(ter.goals[2, j, 3, 0], y)                     # third tread: 3 risers up
    assert top == pytest.approx(3 * ter.obstacle_value[2, j, 0], abs=0.03)
    assert abs(ter.height_at(ter.goals[2, j, -1, 0], y)) < 0.03          # back down at the end


def test_curriculum_promote_demote_saturate():
    cur = env_cfg().curriculum
    lv = torch.tensor([0, 1, 2, 2, 1])
    dist = torch.tensor([20.0, 1.0, 20.0, 5.0, 6.0])
    v = torch.full((5,), 1.0)                           # target = 20 m: promote > 16, demote < 8
    allg = torch.tensor([False, False, False, False, True])
    new = T.update_levels(lv, dist, v, 20.0, allg, cur, num_rows=3)
    assert new.tolist() == [1, 0, 2, 1, 2]             # up, down, saturated at top, down, up (all goals)
    rnd = T.update_levels(lv, dist, v, 20.0, allg, OmegaConf.merge(cur, {"top": "random"}), num_rows=3)
    assert 0 <= rnd[2].item() < 3


def curb(s: T.Slot) -> T.Obstacle:
    """A toy obstacle type: a low box of height lerp(params.height, d) and length params.length, params.approach
    into the slot; the waypoint on its top."""
    h = T._lerp(s.params["height"], s.difficulty)
    xa, xb = s.canvas.block(s.x0 + float(s.params["approach"]), float(s.params["length"]), h)
    return T.Obstacle(goal_x=(xa + xb) / 2, value=h, extent=(xa, xb))


CURB_TASK = {"ladder": False, "proportions": {"curb": 1.0},
             "params": {"curb": {"height": [0.05, 0.25], "length": 0.6, "approach": 0.5}}}


@pytest.fixture
def with_curb(monkeypatch):
    """The toy type registered for one test: one function, as docs/extending.md describes."""
    monkeypatch.setitem(T.OBSTACLES, "curb", curb)
    assert T.TILE_TYPES[-1] == "curb" and T.TYPE_ID["curb"] == len(T.TILE_TYPES) - 1
    return curb


@pytest.mark.parametrize("exact", [False, True])
def test_a_new_obstacle_type_is_one_function_and_one_config_block(with_curb, exact):
    cfg = env_cfg(terrain={"box_exact": exact})
    ter = T.generate(cfg.terrain, OmegaConf.create(CURB_TASK))
    assert (ter.tile_type == T.TYPE_ID["curb"]).all()
    for i in range(ter.num_rows):
        h = 0.05 + 0.2 * i / (ter.num_rows - 1)
        np.testing.assert_allclose(ter.obstacle_value[i], h)
        for j in range(ter.num_cols):
            y = ter.goals[i, j, 0, 1]
            for k in range(ter.obstacle_value.shape[2]):
                xa, xb = ter.obstacle_x[i, j, k]
                assert xb - xa == pytest.approx(0.6, abs=1e-9 if exact else ter.resolution)
                assert xa < ter.goals[i, j, k + 1, 0] < xb                   # the waypoint on its top
                if not exact:                                                # the heightfield: snapped cells
                    assert ter.height_at((xa + xb) / 2, y) == pytest.approx(h, abs=0.03)
                    assert abs(ter.height_at(xa - 0.15, y)) < 0.03
            # the box profile: one segment at the curb's height per obstacle, its edges where obstacle_x says
            prof = ter.profile[i, j][~np.isnan(ter.profile[i, j, :, 0])]
            tops = prof[np.isclose(prof[:, 2], h)]
            assert len(tops) == ter.obstacle_value.shape[2]
            np.testing.assert_allclose(tops[:, :2], ter.obstacle_x[i, j], atol=1e-9)


def test_an_unregistered_type_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown tile type 'curb'.*'flat', 'gap'"):
        T.generate(env_cfg().terrain, OmegaConf.create(CURB_TASK))
