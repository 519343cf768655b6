"""Parkour terrain: a grid of difficulty rows x type columns (Extreme Parkour layout), as a heightfield or boxes.

Tile (level i, column j) covers world x in [i*L, (i+1)*L), y in [j*W, (j+1)*W) (L = tile_length along the running
direction +x, W = tile_width); a flat border surrounds the grid.  Heights are metres, indexed [row=y, col=x];
heights[r, c] is the terrain height at the vertex (origin_x + c*res, origin_y + r*res), which is also how MuJoCo
interpolates its hfield.

Each tile: a flat start platform, then `num_obstacles` obstacles, one per equal slot, then an end margin. A column's
type (task.terrain.proportions) names the obstacle function (OBSTACLES: flat, gap, platform, hurdle, step) that
paints each of its slots on the tile's TileCanvas and returns the obstacle's waypoint x, value and extent; `generate`
is the grid loop around them.
Waypoints per tile: start, one per obstacle (gap centre / platform top centre / hurdle / stair tread), end.
Metadata per obstacle: its value (gap width, platform height, hurdle height, step height) and x extent, so evaluation
can report the farthest gap / highest platform the robot got past.  Both are the geometry as built on the grid, not the
nominal draw: an obstacle's length (gap width, box length, hurdle thickness) is snapped to whole cells, and its edges
are where the heightfield puts them (below).

Box terrain (``physics: boxes``): every obstacle spans its tile's width, so a tile's noise-free height is a function
of x alone, piecewise constant: a few segments [x0, x1) at height `top`, with their boundaries at the same ramp
midpoints as the heightfield's edges. The physics can then give each robot its own tile as a handful of boxes (one per
segment, from a floor below the map up to `top`; the first and last segment, and the width, extended by `box_apron`)
instead of the one heightfield of the whole map: closed-form contacts against a few boxes instead of a GJK loop over
heightfield prisms (docs/performance.md). Its edges are the segment boundaries where the height jumps by more than
`edge_threshold`. With ``box_exact`` the segments are the obstacles as drawn (a 0.83 m gap is 0.83 m wide), not
their snapped cells, and so is the obstacle metadata. The heightfield's vertex noise has no place in boxes; instead
``box_roughness`` splits the flat ground between obstacles into pieces of random length, each raised or lowered by
up to the tile's amplitude (steps of a few centimetres that a shuffling gait trips over, as EP's noise does).

Edges (clearance reward, paper: "M returns 1 if p_i is within 5 cm of an edge"): the heightfield is linear between
vertices, so a jump > `edge_threshold` between neighbouring vertices of the noise-free field is a ramp over that one
cell, and the ideal edge is the ramp's midpoint (half a cell from either vertex).  `ramp_x` / `ramp_y` mark those
cells; a point is on an edge iff it is within `edge_width` (along x / y) of the midpoint of a ramp on its own nearest
vertex row (x-ramps) or column (y-ramps): a 2 * edge_width band centred on each edge.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Slot:
    """What an obstacle function gets: the ``index``-th of a tile's ``count`` equal obstacle slots."""

    x0: float                    # world x where the slot starts
    length: float                # m along x
    difficulty: float            # d in [0, 1]: the tile's level, or its rung of the ladder (task.terrain.ladder)
    index: int
    count: int
    params: Mapping | None       # task.terrain.params.<type> (None where the task has no block for the type)
    rng: np.random.Generator     # the terrain's generator: draw from it in a fixed order
    canvas: TileCanvas           # where the obstacle paints itself


@dataclass
class Obstacle:
    """What an obstacle function returns, besides what it painted on the canvas."""

    goal_x: float                # world x of its waypoint (the waypoint's y is drawn by the grid loop)
    value: float                 # what evaluation reports of it (gap width as built, platform / hurdle / step height)
    extent: tuple[float, float]  # world x [x0, x1) it spans; cleared once the hind hips are past x1
    depth: float = 0.0           # a gap's pit depth


class TileCanvas:
    """One tile of the noise-free height grid, painted by its obstacles along x (every obstacle spans the tile's
    width). ``block`` snaps an obstacle's start to a vertex and its length to whole cells (so a width / length ladder
    stays monotone on the grid) and returns its built edges: the ramp midpoints, or with ``exact`` (box_exact) the
    edges as drawn. Every paint is also kept as drawn (``feats``), from which the exact box profile is built."""

    def __init__(self, base: np.ndarray, rows: slice, c0: int, tile_cells: int, x0: float, x1: float,
                 origin_x: float, res: float, exact: bool):
        self.base, self.rows, self.c0, self.tile_cells = base, rows, c0, tile_cells
        self.x0, self.x1, self.origin_x, self.res, self.exact = x0, x1, origin_x, res, exact
        self.floor = 0.0                                       # the ground's height after the last paint (steps)
        self.feats: list[tuple[float, float, float]] = []     # (x0, x1, z) as drawn, in painting order

    def cells(self, m: float) -> int:
        return int(round(m / self.res))

    def vertex(self, x: float) -> int:
        """The vertex column of world x in this tile."""
        return self.c0 + self.cells(x - self.x0)

    def edge_x(self, c: int) -> float:
        """World x of the edge that starts / ends at vertex c: the midpoint of the ramp between c - 1 and c."""
        return self.origin_x + (c - 0.5) * self.res

    def block(self, x: float, length: float, z: float) -> tuple[float, float]:
        """Raise (z > 0) or sink (z < 0) [x, x + length) to z; returns its built edges."""
        ca = self.vertex(x)
        cb = ca + self.cells(length)
        self.base[self.rows, ca:cb] = z
        self.feats.append((x, x + length, z))
        return (x, x + length) if self.exact else (self.edge_x(ca), self.edge_x(cb))

    def rise(self, x: float, z: float) -> float:
        """The ground from x to the tile's end at z (a stair's riser and tread; later risers overwrite the rest of
        the tile); returns the riser's built edge."""
        ca = self.vertex(x)
        self.base[self.rows, ca: self.c0 + self.tile_cells] = z
        self.feats.append((x, self.x1, z))
        self.floor = z
        return x if self.exact else self.edge_x(ca)


# The obstacle types: name -> function(Slot) -> Obstacle, in type-id order (tile_type holds the index). A new type is
# one function registered with @obstacle("name") and its block in a task's terrain (proportions + params).
OBSTACLES: dict[str, Callable[[Slot], Obstacle]] = {}


def obstacle(name: str):
    """Register the decorated function as the obstacle of tile type ``name``."""
    def register(fn: Callable[[Slot], Obstacle]) -> Callable[[Slot], Obstacle]:
        if name in OBSTACLES:
            raise ValueError(f"obstacle type {name!r} is already registered")
        OBSTACLES[name] = fn
        return fn
    return register


class _TypeNames(Sequence):
    """The registered type names in type-id order (a live view of OBSTACLES)."""

    def __getitem__(self, i):
        return tuple(OBSTACLES)[i]

    def __len__(self) -> int:
        return len(OBSTACLES)

    def __repr__(self) -> str:
        return repr(tuple(OBSTACLES))


class _TypeIds(Mapping):
    """type name -> its id, the index stored in Terrain.tile_type (a live view of OBSTACLES)."""

    def __getitem__(self, name: str) -> int:
        try:
            return tuple(OBSTACLES).index(name)
        except ValueError:
            raise KeyError(name) from None

    def __iter__(self):
        return iter(OBSTACLES)

    def __len__(self) -> int:
        return len(OBSTACLES)


TILE_TYPES: Sequence[str] = _TypeNames()
TYPE_ID: Mapping[str, int] = _TypeIds()


def _lerp(rng_pair, d):
    lo, hi = rng_pair
    return lo + (hi - lo) * d


def _fits(kind: str, need: float, slot: float) -> None:
    if need > slot + 1e-9:
        raise ValueError(f"a {kind} needs {need:.2f} m but each obstacle slot is {slot:.2f} m: lengthen the tile "
                         "or use fewer obstacles")


@obstacle("flat")
def flat(s: Slot) -> Obstacle:
    """Nothing: the waypoint at the slot's centre."""
    gx = s.x0 + s.length / 2
    return Obstacle(goal_x=gx, value=0.0, extent=(gx, gx))


@obstacle("gap")
def gap(s: Slot) -> Obstacle:
    """A pit across the tile, width lerp(params.width, d), depth ~ U(params.depth), at least params.landing of flat
    ground before and after it inside the slot; the waypoint over its middle."""
    p = s.params
    w = _lerp(p["width"], s.difficulty)
    margin = float(p["landing"])
    _fits("gap", w + 2 * margin, s.length)
    x = s.x0 + s.rng.uniform(margin, max(margin, s.length - w - margin))
    dep = s.rng.uniform(*p["depth"])
    xa, xb = s.canvas.block(x, w, -dep)
    return Obstacle(goal_x=(xa + xb) / 2, value=xb - xa, extent=(xa, xb), depth=dep)


@obstacle("platform")
def platform(s: Slot) -> Obstacle:
    """A box to jump onto, height lerp(params.height, d), length ~ U(params.length), params.approach of flat ground
    before and after it; the waypoint on its top."""
    p = s.params
    h = _lerp(p["height"], s.difficulty)
    ln = s.rng.uniform(*p["length"])
    approach = float(p["approach"])
    _fits("platform", float(p["length"][0]) + 2 * approach, s.length)
    ln = min(ln, s.length - 2 * approach)
    x = s.x0 + s.rng.uniform(approach, s.length - ln - approach + 1e-9)
    xa, xb = s.canvas.block(x, ln, h)
    return Obstacle(goal_x=(xa + xb) / 2, value=h, extent=(xa, xb))


@obstacle("hurdle")
def hurdle(s: Slot) -> Obstacle:
    """A bar to jump over, height ~ U(lerp(params.height_lo, d), lerp(params.height_hi, d)), thickness
    lerp(params.thickness, d)."""
    p = s.params
    d = s.difficulty
    h = s.rng.uniform(_lerp(p["height_lo"], d), _lerp(p["height_hi"], d))
    t = _lerp(p["thickness"], d)
    approach = float(p["approach"])
    _fits("hurdle", t + 2 * approach, s.length)
    xa, xb = s.canvas.block(s.x0 + s.rng.uniform(approach, s.length - t - approach), t, h)
    return Obstacle(goal_x=(xa + xb) / 2, value=h, extent=(xa, xb))


@obstacle("step")
def step(s: Slot) -> Obstacle:
    """An up-then-down stair: the first half of a tile's obstacles climb by lerp(params.height, d), the second half
    descend; the riser at mid-slot, the tread to the slot's end."""
    h = _lerp(s.params["height"], s.difficulty)
    z = s.canvas.floor + h if s.index < s.count // 2 else s.canvas.floor - h
    xa = s.canvas.rise(s.x0 + s.length / 2, z)
    return Obstacle(goal_x=s.x0 + s.length * 0.75, value=h, extent=(xa, s.x0 + s.length))


@dataclass
class Terrain:
    heights: np.ndarray          # (ny, nx) float32 metres, [row=y, col=x]
    # edges (module docstring): ramp_x[r, c] = an edge between vertices [r, c] and [r, c + 1], i.e. at world
    # x = origin_x + (c + 0.5) * resolution on row r; ramp_y[r, c] likewise between [r, c] and [r + 1, c]
    ramp_x: np.ndarray           # (ny, nx - 1) bool
    ramp_y: np.ndarray           # (ny - 1, nx) bool
    edge_width: float            # a point within this distance (m) of an edge is on it (HeightSampler.on_edge)
    origin_xy: tuple             # world xy of heights[0, 0]
    resolution: float
    num_rows: int                # difficulty levels
    num_cols: int                # type columns
    tile_length: float
    tile_width: float
    tile_type: np.ndarray        # (R, C) int, index into TILE_TYPES
    difficulty: np.ndarray       # (R, C, n_obs) float in [0, 1] used for each obstacle
    goals: np.ndarray            # (R, C, G, 2) world xy, G = n_obs + 2
    spawn_xy: np.ndarray         # (R, C, 2) world xy of the spawn point
    obstacle_value: np.ndarray   # (R, C, n_obs) gap width (as built) / platform / hurdle / step height (m)
    obstacle_x: np.ndarray       # (R, C, n_obs, 2) world x [x0, x1): the built edges of a gap / platform / hurdle
                                 # (ramp midpoints); a step's riser edge and its slot end; a flat slot's centre twice
    obstacle_depth: np.ndarray   # (R, C, n_obs) pit depth for gaps (0 otherwise)
    # box terrain (env.terrain.physics = boxes, module docstring): each tile's noise-free height along x as segments
    profile: np.ndarray          # (R, C, S, 3) [x0, x1, top] per segment, runs of equal height, NaN-padded to S
    profile_edge: np.ndarray     # (R, C, S - 1) bool: the boundary between segments k and k + 1 is an edge
    profile_y: np.ndarray        # (R, C, 2) y extent [y0, y1] of the tile's boxes

    @property
    def num_goals(self) -> int:
        return self.goals.shape[2]

    def height_at(self, x: float, y: float) -> float:
        """Nearest-vertex height (numpy, for tests and spawning)."""
        c = int(round((x - self.origin_xy[0]) / self.resolution))
        r = int(round((y - self.origin_xy[1]) / self.resolution))
        return float(self.heights[r, c])


def column_types(task_cfg, num_cols: int) -> list[str]:
    """Assign a tile type to each column from the task's proportions (cumulative, as EP)."""
    names = [n for n in task_cfg["proportions"] if float(task_cfg["proportions"][n]) > 0]
    for n in names:
        if n not in TYPE_ID:
            raise ValueError(f"unknown tile type {n!r}; known: {TILE_TYPES}")
    p = np.array([float(task_cfg["proportions"][n]) for n in names])
    cum = np.cumsum(p / p.sum())
    out = []
    for j in range(num_cols):
        choice = (j + 0.5) / num_cols
        out.append(names[int(np.searchsorted(cum, choice))])
    return out


def generate(env_terrain_cfg, task_cfg, seed: int | None = None) -> Terrain:
    """Build the heightfield and tile metadata. env_terrain_cfg = cfg.env.terrain, task_cfg = cfg.task.terrain.
    Each tile of a column is painted by its type's obstacle function (OBSTACLES), one call per slot."""
    tc = env_terrain_cfg
    res = float(tc["resolution"])
    R, C = int(tc["num_rows"]), int(tc["num_cols"])
    L, W = float(tc["tile_length"]), float(tc["tile_width"])
    border = float(tc["border"])
    n_obs = int(tc["num_obstacles"])
    rng = np.random.default_rng(int(tc["seed"]) if seed is None else seed)
    ladder = bool(task_cfg["ladder"])

    def cells(m):
        return int(round(m / res))

    tl, tw, bc = cells(L), cells(W), cells(border)
    nx, ny = R * tl + 2 * bc + 1, C * tw + 2 * bc + 1
    base = np.zeros((ny, nx), np.float64)          # noise-free field (the edges are found on it)
    noise = np.zeros((ny, nx), np.float64)
    origin = (-border, -border)
    types = column_types(task_cfg, C)

    tile_type = np.zeros((R, C), np.int64)
    difficulty = np.zeros((R, C, n_obs))
    goals = np.zeros((R, C, n_obs + 2, 2))
    spawn = np.zeros((R, C, 2))
    value = np.zeros((R, C, n_obs))
    ox = np.zeros((R, C, n_obs, 2))
    depth_out = np.zeros((R, C, n_obs))

    start = float(tc["start_platform"])
    end_margin = float(tc["end_margin"])
    slot = (L - start - end_margin) / n_obs
    if slot <= 0:
        raise ValueError(f"tile_length {L} leaves no room for obstacles after start {start} and end {end_margin}")
    lat = float(tc["lateral_offset"])
    rough = tc["roughness"]
    vres = float(tc["vertical_resolution"])
    params = task_cfg["params"]
    # the heightfield physics stands on the snapped cells, so its metadata stays snapped whatever box_exact says
    exact = tc["physics"] == "boxes" and bool(tc["box_exact"])
    tile_feats = {}

    for i in range(R):
        for j in range(C):
            kind = types[j]
            tile_type[i, j] = TYPE_ID[kind]
            x0, y0 = i * L, j * W
            c0, r0 = bc + i * tl, bc + j * tw                      # vertex index of the tile corner
            canvas = TileCanvas(base, slice(r0, r0 + tw), c0, tl, x0, x0 + L, origin[0], res, exact)
            tile_feats[i, j] = canvas.feats
            yc = y0 + W / 2
            spawn[i, j] = (x0 + float(tc["spawn_x"]), yc)
            goals[i, j, 0] = (x0 + start - 0.5, yc)
            goals[i, j, -1] = (x0 + L - end_margin / 2, yc)
            for k in range(n_obs):
                # difficulty: the tile's level, or a ladder from this level to the next across the tile
                d = i / max(R - 1, 1)
                if ladder:
                    d = (i + k / n_obs) / max(R - 1, 1)
                d = float(min(d, 1.0))
                difficulty[i, j, k] = d
                gy = yc + rng.uniform(-lat, lat)
                ob = OBSTACLES[kind](Slot(x0 + start + k * slot, slot, d, k, n_obs, params.get(kind), rng, canvas))
                goals[i, j, k + 1] = (ob.goal_x, gy)
                value[i, j, k] = ob.value
                ox[i, j, k] = ob.extent
                depth_out[i, j, k] = ob.depth
            amp = rng.uniform(*rough)
            sl = (slice(r0, r0 + tw + 1), slice(c0, c0 + tl + 1))
            noise[sl] = np.round(rng.uniform(-amp, amp, size=base[sl].shape) / vres) * vres
    heights = (base + noise).astype(np.float32)
    threshold = float(tc["edge_threshold"])
    ramp_x, ramp_y = edge_ramps(base, threshold)                      # noise-free: roughness makes no edges
    apron = tc["box_apron"]
    if exact:
        rough_rng = np.random.default_rng([int(tc["seed"]) if seed is None else seed, 1])  # obstacles draw as without
        runs = {k: exact_runs(f, k[0] * L, L, start, tc["box_roughness"], rough_rng, vres)
                for k, f in tile_feats.items()}
        profile, profile_y = pack_profiles(runs, R, C, L, W, apron)
    else:
        profile, profile_y = tile_profiles(base, R, C, bc, tl, tw, origin[0], res, L, W, apron)
    return Terrain(heights=heights, ramp_x=ramp_x, ramp_y=ramp_y, edge_width=float(tc["edge_width"]),
                   origin_xy=origin, resolution=res, num_rows=R, num_cols=C,
                   tile_length=L, tile_width=W, tile_type=tile_type, difficulty=difficulty, goals=goals,
                   spawn_xy=spawn, obstacle_value=value, obstacle_x=ox, obstacle_depth=depth_out,
                   profile=profile, profile_edge=np.abs(np.diff(profile[..., 2], axis=-1)) > threshold,
                   profile_y=profile_y)


def tile_profiles(base, R, C, bc, tl, tw, origin_x, res, L, W, apron):
    """(profile (R, C, S, 3), profile_y (R, C, 2)) of the noise-free field ``base`` (module docstring). A run of
    equal vertices [ca, cb) spans x from the ramp midpoint before ca to the one before cb, as the heightfield's edges;
    the first and last run of a tile reach ``apron[0]`` beyond it, and its boxes ``apron[1]`` beyond its sides."""
    runs = {}
    for i in range(R):
        for j in range(C):
            row = base[bc + j * tw, bc + i * tl: bc + (i + 1) * tl]          # the tile's vertices along x
            starts = np.r_[0, np.flatnonzero(np.diff(row) != 0) + 1]
            ends = np.r_[starts[1:], tl]
            x0 = origin_x + (bc + i * tl + starts - 0.5) * res
            x1 = origin_x + (bc + i * tl + ends - 0.5) * res
            runs[i, j] = np.stack([x0, x1, row[starts]], -1)
    return pack_profiles(runs, R, C, L, W, apron)


def exact_runs(feats, x0, L, start, roughness, rng, vres: float) -> np.ndarray:
    """(k, 3) runs [x0, x1, top] of one tile [x0, x0 + L) from its obstacles as drawn (``feats``: (xa, xb, z) painted
    in order over flat ground at 0; a step's paint reaches the tile's end). ``roughness`` (None / enabled false: none):
    the ground the obstacles left, after the start platform, split into pieces of length U(piece) each at
    U(-a, a), a ~ U(amplitude) per tile, quantised to ``vertical_resolution``."""
    cuts = sorted({x0, x0 + L, *[v for xa, xb, _ in feats for v in (xa, xb) if x0 < v < x0 + L]})
    mids = np.array([(a + b) / 2 for a, b in zip(cuts[:-1], cuts[1:])])
    top, ground = np.zeros(len(mids)), np.ones(len(mids), bool)
    for xa, xb, z in feats:                                         # later paint wins (a stair's risers)
        on = (mids >= xa) & (mids < xb)
        top[on], ground[on] = z, False
    runs = [[a, b, t, g] for a, b, t, g in zip(cuts[:-1], cuts[1:], top, ground)]
    if roughness is not None and bool(roughness["enabled"]):
        amp = rng.uniform(*[float(v) for v in roughness["amplitude"]])
        lo, hi = (float(v) for v in roughness["piece"])
        rough = []
        for a, b, t, g in runs:
            a0 = max(a, x0 + start) if g else b                      # the start platform stays flat (spawn, run-up)
            if a0 > a:
                rough.append([a, a0, t, g])
            while a0 < b - 1e-9:
                b0 = min(b, a0 + rng.uniform(lo, hi))
                if b - b0 < lo:                                      # no sliver at the end: the last piece takes it
                    b0 = b
                rough.append([a0, b0, t + np.round(rng.uniform(-amp, amp) / vres) * vres, g])
                a0 = b0
        runs = rough
    merged = []
    for a, b, t, _ in runs:
        if merged and abs(merged[-1][2] - t) < 1e-12:
            merged[-1][1] = b
        else:
            merged.append([a, b, t])
    return np.array(merged)


def pack_profiles(runs: dict, R, C, L, W, apron):
    """(profile (R, C, S, 3), profile_y (R, C, 2)) from each tile's runs (k, 3): its first and last run reach
    ``apron[0]`` beyond the tile, its boxes ``apron[1]`` beyond its sides; NaN-padded to the longest tile."""
    ax, ay = float(apron[0]), float(apron[1])
    for (i, _), r in runs.items():
        r[0, 0], r[-1, 1] = i * L - ax, (i + 1) * L + ax
    S = max(len(r) for r in runs.values())
    profile = np.full((R, C, S, 3), np.nan)
    profile_y = np.zeros((R, C, 2))
    for (i, j), r in runs.items():
        profile[i, j, :len(r)] = r
        profile_y[i, j] = (j * W - ay, (j + 1) * W + ay)
    return profile, profile_y


def profile_boxes(profile: torch.Tensor, y_range: torch.Tensor, floor: float, hidden_below: float = 10.0):
    """Boxes of profiles (k, S, 3) over y ranges (k, 2), standing on ``floor``: (centre (k, S, 3), half extents
    (k, S, 3)). Padding segments (NaN) become small boxes ``hidden_below`` metres under the floor, out of reach."""
    x0, x1, top = profile.unbind(-1)
    pad = torch.isnan(top)
    y0, y1 = y_range[:, None, 0].expand_as(x0), y_range[:, None, 1].expand_as(x0)
    centre = torch.stack([(x0 + x1) / 2, (y0 + y1) / 2, (top + floor) / 2], -1)
    half = torch.stack([(x1 - x0) / 2, (y1 - y0) / 2, (top - floor) / 2], -1)
    # device-side fills, no host-to-device copy: the CUDA graph of ParkourEnv's "boxes" phase records this
    hidden = torch.zeros_like(centre)
    hidden[..., 2] = floor - hidden_below
    centre = torch.where(pad[..., None], hidden, centre)
    half = torch.where(pad[..., None], 0.05, half)
    return centre, half


def edge_ramps(h: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(ramp_x (ny, nx - 1), ramp_y (ny - 1, nx)): the cells across which h jumps by more than threshold along x / y."""
    return np.abs(np.diff(h, axis=1)) > threshold, np.abs(np.diff(h, axis=0)) > threshold


# ---------------------------------------------------------------------------------------------------------------------
# torch side: height scan, edge lookup, curriculum
# ---------------------------------------------------------------------------------------------------------------------
def scan_grid(scan_cfg, device) -> torch.Tensor:
    """EP's measured points relative to the base (yaw frame): (P, 2), x-major (12 x 11 = 132 by default)."""
    x = torch.linspace(float(scan_cfg["x"][0]), float(scan_cfg["x"][1]), int(scan_cfg["x"][2]), device=device)
    y = torch.linspace(float(scan_cfg["y"][0]), float(scan_cfg["y"][1]), int(scan_cfg["y"][2]), device=device)
    gx, gy = torch.meshgrid(x, y, indexing="ij")
    return torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=-1)


class _Sampler:
    def scan(self, base_pos: torch.Tensor, yaw: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """Heights at the yaw-rotated scan points around each base: (N, P) world heights."""
        return self.heights(scan_xy(base_pos, yaw, points))


class HeightSampler(_Sampler):
    """Bilinear lookup of the shared heightfield on the device (the same array the physics uses)."""

    def __init__(self, terrain: Terrain, device):
        self.device = torch.device(device)
        self.h = torch.as_tensor(terrain.heights, dtype=torch.float32, device=self.device)
        self.x0, self.y0 = float(terrain.origin_xy[0]), float(terrain.origin_xy[1])
        self.res = float(terrain.resolution)
        self.ny, self.nx = self.h.shape
        as_bool = dict(dtype=torch.bool, device=self.device)
        self.ramp_x = torch.as_tensor(terrain.ramp_x, **as_bool)                    # (ny, nx - 1): [row, cell]
        self.ramp_y_t = torch.as_tensor(terrain.ramp_y, **as_bool).T.contiguous()  # (nx, ny - 1): [col, cell]
        # edge_width in cells; a point at u in [f, f + 1) can only be within it of the midpoints f + o + 0.5 with
        # |o| <= k + 0.5, so on_edge checks those few cells around floor(u)
        self.edge_k = float(terrain.edge_width) / self.res
        n = int(math.ceil(self.edge_k + 0.5))
        self._edge_offsets = torch.arange(-n, n + 1, device=self.device)

    def _frac_index(self, xy: torch.Tensor):
        # nan_to_num: a NaN position must not become an out-of-range index (NaN.long() is INT64_MIN)
        u = ((xy[..., 0] - self.x0) / self.res).nan_to_num(0.0).clamp(0, self.nx - 1.001)
        v = ((xy[..., 1] - self.y0) / self.res).nan_to_num(0.0).clamp(0, self.ny - 1.001)
        return u, v

    def heights(self, xy: torch.Tensor, worlds=None) -> torch.Tensor:
        """xy (..., 2) world -> (...) terrain height, bilinear between vertices, clamped at the border (the field is
        every robot's: ``worlds`` is accepted for ProfileSampler's interface and ignored)."""
        u, v = self._frac_index(xy)
        c0, r0 = u.floor().long(), v.floor().long()
        fu, fv = u - c0, v - r0
        h = self.h
        h00 = h[r0, c0]
        h01 = h[r0, c0 + 1]
        h10 = h[r0 + 1, c0]
        h11 = h[r0 + 1, c0 + 1]
        return (h00 * (1 - fu) + h01 * fu) * (1 - fv) + (h10 * (1 - fu) + h11 * fu) * fv

    def on_edge(self, xy: torch.Tensor) -> torch.Tensor:
        """xy (..., 2) -> bool (...): within edge_width of an edge (module docstring), along x to the ramps of the
        nearest vertex row, along y to those of the nearest vertex column."""
        u, v = self._frac_index(xy)
        return self._near_ramp(u, v.round().long(), self.ramp_x) | self._near_ramp(v, u.round().long(), self.ramp_y_t)

    def _near_ramp(self, along: torch.Tensor, line: torch.Tensor, ramps: torch.Tensor) -> torch.Tensor:
        """along: fractional vertex coordinate across the ramps, line: the vertex row / column they lie on (...);
        ramps (lines, cells).  True where a ramp cell of that line has its midpoint within edge_width of `along`."""
        cell = along.floor().long()[..., None] + self._edge_offsets            # (..., 2n + 1) candidate cells
        near = ((along[..., None] - (cell + 0.5)).abs() <= self.edge_k) & (cell >= 0) & (cell < ramps.shape[1])
        return (near & ramps[line[..., None], cell.clamp(0, ramps.shape[1] - 1)]).any(-1)

    def assign(self, mask: torch.Tensor, levels: torch.Tensor, cols: torch.Tensor) -> None:
        """The shared field is every robot's terrain: nothing to do when robots change tiles (ProfileSampler)."""


def scan_xy(base_pos: torch.Tensor, yaw: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """World xy (N, P, 2) of the scan points (P, 2), yaw-rotated around each base (N, 3)."""
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    px, py = points[None, :, 0], points[None, :, 1]
    wx = base_pos[:, None, 0] + c * px - s * py
    wy = base_pos[:, None, 1] + s * px + c * py
    return torch.stack([wx, wy], dim=-1)


class ProfileSampler(_Sampler):
    """The box terrain (module docstring) as each robot's physics has it: robot w stands on its own tile's profile
    (``assign``), ``floor`` outside the tile's boxes. Every query's leading dimension is the robot (N, ...)."""

    def __init__(self, terrain: Terrain, num_worlds: int, floor: float, device):
        self.device = torch.device(device)
        f32 = dict(dtype=torch.float32, device=self.device)
        self.tile_profile = torch.as_tensor(terrain.profile, **f32)                  # (R, C, S, 3)
        self.tile_edge = torch.as_tensor(terrain.profile_edge, device=self.device)    # (R, C, S - 1)
        self.tile_y = torch.as_tensor(terrain.profile_y, **f32)                       # (R, C, 2)
        S = self.tile_profile.shape[2]
        self.profile = torch.full((num_worlds, S, 3), float("nan"), **f32)           # robot w's tile, updated in place
        self.edge = torch.zeros(num_worlds, S - 1, dtype=torch.bool, device=self.device)
        self.y = torch.zeros(num_worlds, 2, **f32)
        self.floor = float(floor)
        self.edge_width = float(terrain.edge_width)

    def assign(self, mask: torch.Tensor, levels: torch.Tensor, cols: torch.Tensor) -> None:
        """Robots in ``mask`` (N,) now stand on tile (levels, cols) (N,); in place, so captured graphs may call it."""
        m = mask[:, None]
        self.profile.copy_(torch.where(m[..., None], self.tile_profile[levels, cols], self.profile))
        self.edge.copy_(torch.where(m, self.tile_edge[levels, cols], self.edge))
        self.y.copy_(torch.where(m, self.tile_y[levels, cols], self.y))

    def _flat(self, xy: torch.Tensor, worlds):
        n = xy.shape[0]
        sel = slice(None) if worlds is None else torch.as_tensor(worlds, device=self.device).reshape(-1)
        yr = self.y[sel]
        x, y = xy[..., 0].reshape(n, -1, 1), xy[..., 1].reshape(n, -1)             # (N, M, 1), (N, M)
        inside = (y >= yr[:, :1]) & (y < yr[:, 1:])
        return x, inside, sel

    def heights(self, xy: torch.Tensor, worlds=None) -> torch.Tensor:
        """xy (N, ..., 2) world -> (N, ...) height of robot n's terrain under each point; with ``worlds`` (k,), xy is
        (k, ..., 2) for those robots."""
        x, inside, sel = self._flat(xy, worlds)
        x0, x1, top = (v[:, None, :] for v in self.profile[sel].unbind(-1))          # (N, 1, S)
        on = (x >= x0) & (x < x1)                                                      # NaN padding: False
        h = torch.where(on, top, torch.zeros_like(top)).sum(-1)
        h = torch.where(inside & on.any(-1), h, torch.full_like(h, self.floor))
        return h.reshape(xy.shape[:-1])

    def on_edge(self, xy: torch.Tensor) -> torch.Tensor:
        """xy (N, ..., 2) -> bool (N, ...): within edge_width (along x) of one of robot n's edges."""
        x, inside, sel = self._flat(xy, None)
        boundary = self.profile[:, None, :-1, 1]                                      # (N, 1, S - 1): x1 of k
        near = ((x - boundary).abs() <= self.edge_width) & self.edge[:, None, :]
        return (near.any(-1) & inside).reshape(xy.shape[:-1])


def update_levels(levels: torch.Tensor, distance: torch.Tensor, v_cmd: torch.Tensor, episode_s: float,
                  all_goals: torch.Tensor, cur_cfg, num_rows: int, generator: torch.Generator | None = None,
                  rnd: torch.Tensor | None = None):
    """EP curriculum: promote if the robot went > promote*v_cmd*T (or reached every goal), demote if < demote*v_cmd*T.
    Beyond the top: saturate (default) or a random level ("random", as EP; `rnd` = pre-drawn levels, else drawn)."""
    target = v_cmd * episode_s
    up = (distance > float(cur_cfg["promote"]) * target) | all_goals
    down = (distance < float(cur_cfg["demote"]) * target) & ~up
    new = (levels + up.long() - down.long()).clamp(min=0)
    if str(cur_cfg["top"]) == "random":
        if rnd is None:
            rnd = torch.randint(0, num_rows, levels.shape, device=levels.device, generator=generator)
        return torch.where(new >= num_rows, rnd, new)
    return new.clamp(max=num_rows - 1)
