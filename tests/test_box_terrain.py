"""Box terrain (env.terrain.physics = boxes): each robot's own tile as boxes, the profile its observations read.

The profile must be the noise-free heightfield of the same tile, each world must stand on its own boxes (two robots at
the same xy on different tiles stand at different heights in one simulation), and a robot changing tiles must get its
new tile's boxes in the solver.
"""

from __future__ import annotations


import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from tests.conf import group
from envs import morphology as morph
from envs import terrain as T
from envs.sim import QuadrupedSim
from tests.test_sim import ETA, hold



def parkour_terrain(rows=3, cols=5, **terrain):
    """The parkour task's terrain, with flat ground between the obstacles unless a test passes box_roughness (on in
    env/default): the obstacles' geometry is checked against flat ground."""
    terrain = {"box_roughness": {"enabled": False}, **terrain}
    env = OmegaConf.merge(group("env/default"),
                          {"terrain": {"num_rows": rows, "num_cols": cols, "border": 1.0, **terrain}})
    return T.generate(env.terrain, group("task/parkour").terrain)


@pytest.fixture(scope="module")
def ter():
    return parkour_terrain()


@pytest.fixture(scope="module")
def snapped():
    return parkour_terrain(box_exact=False)


def runs_of(ter, i, j):
    p = ter.profile[i, j]
    return p[~np.isnan(p[:, 0])]


def sampler_on_every_tile(ter, floor=-2.0):
    R, C = ter.num_rows, ter.num_cols
    s = T.ProfileSampler(ter, R * C, floor, "cpu")
    lv, col = torch.arange(R * C) // C, torch.arange(R * C) % C
    s.assign(torch.ones(R * C, dtype=torch.bool), lv, col)
    return s, lv, col


def test_profile_is_the_noise_free_heightfield_of_its_tile(snapped):
    """box_exact false: on each tile's centre line, at every vertex more than a cell from a profile boundary, the
    profile's height is the heightfield's up to its roughness; the edges lie at the built obstacle edges
    (obstacle_x)."""
    ter = snapped
    s, lv, col = sampler_on_every_tile(ter)
    rough = 0.02 + 1e-5
    L, W, res = ter.tile_length, ter.tile_width, ter.resolution
    for w in range(len(lv)):
        i, j = int(lv[w]), int(col[w])
        x = np.arange(i * L, (i + 1) * L, res)
        prof = ter.profile[i, j]
        bounds = prof[~np.isnan(prof[:, 0]), 1][:-1]
        keep = np.min(np.abs(x[:, None] - bounds[None, :]), axis=1) > res if len(bounds) else np.ones_like(x, bool)
        x = x[keep]
        y = np.full_like(x, j * W + W / 2)
        got = s.heights(torch.tensor(np.stack([x, y], -1), dtype=torch.float32)[None], worlds=[w])[0].numpy()
        want = np.array([ter.height_at(a, b) for a, b in zip(x, y)])
        assert np.abs(got - want).max() <= rough, (i, j, T.TILE_TYPES[ter.tile_type[i, j]])
        kind = T.TILE_TYPES[ter.tile_type[i, j]]
        if kind in ("gap", "platform"):   # boundaries: the obstacles' edges (a gap under half a cell snaps to none)
            ox = ter.obstacle_x[i, j]
            ox = ox[ox[:, 1] > ox[:, 0] + 1e-9]
            np.testing.assert_allclose(np.sort(bounds), np.sort(ox.reshape(-1)), atol=1e-6)
        # edges: the heightfield's x-ramps on the tile's centre row, inside the tile
        r = int(round((y[0] - ter.origin_xy[1]) / res))
        ramps = ter.origin_xy[0] + (np.flatnonzero(ter.ramp_x[r]) + 0.5) * res
        ramps = ramps[(ramps > i * L) & (ramps < (i + 1) * L)]
        np.testing.assert_allclose(np.sort(prof[:-1, 1][ter.profile_edge[i, j]]), np.sort(ramps), atol=1e-6)


def test_exact_obstacles_are_as_drawn_and_snapped_ones_are_not(ter, snapped):
    """box_exact: every gap is as wide and every platform as high as its level draws it (the task's lerp), its
    boxes span obstacle_x; the snapped terrain of the same seed rounds the gaps to the 0.1 m cells."""
    p = group("task/parkour").terrain.params
    seen = set()
    for i in range(ter.num_rows):
        for j in range(ter.num_cols):
            kind, d = T.TILE_TYPES[ter.tile_type[i, j]], ter.difficulty[i, j]
            r = runs_of(ter, i, j)
            if kind == "gap":
                want = T._lerp(p.gap.width, d)                                 # (k,) one width per obstacle
                holes = r[r[:, 2] < 0]
                np.testing.assert_allclose(holes[:, 1] - holes[:, 0], want, atol=1e-9)
                np.testing.assert_allclose(holes[:, :2], ter.obstacle_x[i, j], atol=1e-9)
                np.testing.assert_allclose(ter.obstacle_value[i, j], want, atol=1e-9)
                gaps = snapped.obstacle_value[i, j]
                assert np.allclose(np.round(gaps / 0.1) * 0.1, gaps, atol=1e-6)   # whole cells
                seen.add(kind)
            elif kind == "platform":
                tops = r[r[:, 2] > 0]
                np.testing.assert_allclose(tops[:, 2], T._lerp(p.platform.height, d), atol=1e-9)
                np.testing.assert_allclose(tops[:, :2], ter.obstacle_x[i, j], atol=1e-9)
                seen.add(kind)
    assert seen == {"gap", "platform"}
    assert not np.allclose(ter.obstacle_value, snapped.obstacle_value)
    # the heightfield physics stands on the cells: its metadata stays snapped with box_exact on
    hf = parkour_terrain(physics="heightfield")
    np.testing.assert_array_equal(hf.obstacle_value, snapped.obstacle_value)


def test_box_roughness_raises_the_ground_between_obstacles_only():
    """box_roughness: the flat ground after the start platform becomes pieces within +-amplitude (quantised), the
    obstacles keep their place and size (the same seed draws them), and the start platform stays flat."""
    amp = 0.03
    flat = parkour_terrain()
    rough = parkour_terrain(box_roughness={"enabled": True, "amplitude": [amp, amp], "piece": [0.4, 0.8]})
    np.testing.assert_array_equal(rough.obstacle_x, flat.obstacle_x)
    np.testing.assert_array_equal(rough.obstacle_value, flat.obstacle_value)
    start = float(group("env/default").terrain.start_platform)
    moved = 0
    for i in range(flat.num_rows):
        for j in range(flat.num_cols):
            r0, r1 = runs_of(flat, i, j), runs_of(rough, i, j)
            assert len(r1) > len(r0)
            x = np.linspace(i * flat.tile_length + 0.01, (i + 1) * flat.tile_length - 0.01, 2000)
            h0 = r0[np.searchsorted(r0[:, 1], x, side="right"), 2]
            h1 = r1[np.searchsorted(r1[:, 1], x, side="right"), 2]
            dz = h1 - h0
            assert np.abs(dz).max() <= amp + 1e-9
            np.testing.assert_allclose(np.round(dz / 0.005) * 0.005, dz, atol=1e-9)
            assert (dz[x < i * flat.tile_length + start] == 0).all()             # spawn and run-up
            moved += int((dz != 0).sum())
    assert moved > 0


def test_profile_sampler_edges_floor_and_scan(ter):
    s, lv, col = sampler_on_every_tile(ter, floor=-2.0)
    gap = max((w for w in range(len(lv)) if T.TILE_TYPES[ter.tile_type[lv[w], col[w]]] == "gap"),
              key=lambda w: int(lv[w]))                                         # the widest gaps (> 0.2 m)
    i, j = int(lv[gap]), int(col[gap])
    xa = float(ter.obstacle_x[i, j, 0, 0])
    yc = j * ter.tile_width + ter.tile_width / 2
    n = len(lv)

    def at(x, y):  # world ``gap`` queries one point, every other world the same point on its own tile
        xy = torch.zeros(n, 1, 2)
        xy[gap, 0] = torch.tensor([x, y])
        return xy

    assert s.on_edge(at(xa + 0.04, yc))[gap, 0] and not s.on_edge(at(xa + 0.08, yc))[gap, 0]
    assert s.heights(at(xa + 0.1, yc))[gap, 0] == pytest.approx(-float(ter.obstacle_depth[i, j, 0]), abs=1e-5)
    outside = ter.profile_y[i, j, 1] + 0.5                                       # beyond the tile's boxes: the floor
    assert s.heights(at(xa - 0.5, outside))[gap, 0] == -2.0
    scan = s.scan(torch.tensor([[xa - 0.6, yc, 0.3]]).expand(n, 3), torch.zeros(n), T.scan_grid(
        {"x": [-0.45, 1.2, 12], "y": [-0.75, 0.75, 11]}, "cpu"))
    assert scan.shape == (n, 132) and (scan[gap] < -0.1).any() and (scan[gap] > -0.05).any()  # the gap ahead


def boxes_sim(tops):
    """Two nominal robots at the same xy, each on one box of top ``tops[w]`` of its own."""
    tops = torch.tensor(tops, dtype=torch.float32)
    prof = torch.tensor([[-5.0, 5.0, 0.0]]).repeat(2, 1, 1)
    prof[:, 0, 2] = tops
    box = T.profile_boxes(prof, torch.tensor([[-5.0, 5.0]] * 2), floor=-1.0)
    h = morph.nominal_standing_height(np.ones(4))[0]
    spawn = np.array([[0.0, 0.0, float(t) + h + 0.02] for t in tops])
    cfg = group("sim/default")
    return QuadrupedSim(np.ones((2, 4)), cfg=cfg, device="cpu", eta=ETA, terrain_boxes=box, plane_height=-1.0,
                        spawn_pos=spawn), prof


def test_each_world_stands_on_its_own_boxes_and_they_move_with_its_tile():
    sim, prof = boxes_sim([0.3, 0.0])
    hold(sim, 1.0)
    z = sim.base_pos[:, 2].clone()
    assert z[0] - z[1] == pytest.approx(0.3, abs=0.01)                          # same xy, different terrain
    assert (sim.foot_contact_force[:, :, 2].sum(-1) > 50).all()                  # both carried by their boxes
    # world 0 moves to a flat tile: its box comes down in the solver, and it stands as world 1 does
    prof[0, 0, 2] = 0.0
    sim.set_terrain_boxes([0], *T.profile_boxes(prof[:1], torch.tensor([[-5.0, 5.0]]), floor=-1.0))
    geom = sim.mujoco_arrays()["geom_pos"][0, sim.layout.terrain_boxes - sim.layout.shape_start]
    assert geom[0, 2] == pytest.approx(-0.5, abs=1e-6)                           # centre of a 0 .. -1 m box
    sim.reset(torch.arange(2), torch.tensor([[0.0, 0.0, float(z[1]) + 0.02]] * 2), torch.zeros(2),
              sim.default_joint_pos.expand(2, -1))
    hold(sim, 1.0)
    assert sim.base_pos[0, 2] == pytest.approx(float(sim.base_pos[1, 2]), abs=0.01)


def test_terrain_boxes_and_a_heightfield_are_exclusive():
    with pytest.raises(ValueError, match="heights=None"):
        QuadrupedSim(np.ones((1, 4)), cfg=group("sim/default"), device="cpu", eta=ETA, heights=np.zeros((3, 3)),
                     terrain_boxes=(np.zeros((1, 1, 3)), np.ones((1, 1, 3))))
