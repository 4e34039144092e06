"""Ground-truth scene labels of a frame, computed from the scene by fixed rules.

Keys: the OR-C2P slots (``wild_drive.batch.SLOTS`` minus ``action``) with values from the closed
vocabularies, plus diagnostic extras (``extra_*``-free names listed in ``EXTRA_KEYS``).

Rules (vehicle frame: bearing = atan2(-x, y), positive to the left):
- weather, illumination: the sequence's condition (camera: colour, contrast, brightness; LiDAR:
  range, clutter, dropouts for rain / snow / fog; illumination only from the camera).
- terrain, difficulty: the most frequent (material, difficulty) of the track under the corridor
  3-12 m ahead of the vehicle (camera: colour / texture; LiDAR: intensity / roughness).
- obstacle, obstacle_direction, obstacle_distance: among the obstacles ahead (bearing within
  +-90 deg, range <= 40 m, a part below 2 m within 3 m of the track edge), the one blocking the corridor
  first, else the nearest; direction bins front (|b| < 10), front_left / front_right (10-35),
  left / right (35-90); distance bins near (< 10 m), mid (10-25 m), far (25-40 m), measured to the
  obstacle's footprint; "none" for all three when there is none. Only left / right obstacles and
  obstacles in darkness or fog are invisible to the camera (its field of view is +-23 deg). Only obstacles the
  frame's sensors show count (``wild_drive.synth.visibility``: a handful of LiDAR returns or camera pixels); a far
  one the scan barely touches is not what an annotator would write.
  ``obstacles_ahead`` lists every obstacle ahead (class, vehicle-frame centre x / y, range, role: ``corridor``,
  ``beside`` or ``off``, the last not counting: off the track, or not shown), the rule's candidates (a dense target,
  not a caption slot).
- availability: the lateral span of the track plus 1 m shoulders over 1-20 m ahead, minus the
  parts (below 2 m) of obstacles on it: no part on the track proper -> clear; a free gap of at
  least 2.6 m left -> partially_blocked; none, or impassable terrain ahead -> blocked.
- free_space: clear -> the bearing bin of the track centre 15 m ahead; partially_blocked -> the bin
  of the widest free gap's centre beside the obstacle; blocked -> left / right, the side on which the blockers end
  sooner, the shorter way around (the world sets a block 0.4-0.8 m off centre, so the two ends differ by a margin
  the sensors resolve); impassable terrain: the side the track bends to.
- terrain under impassable ground: the material the ground there is made of (mud, or rock).
"""

from __future__ import annotations

import numpy as np

from .motion import MIN_GAP_M, SHOULDER_M, blocking_intervals, free_gaps
from .obstacles import Obstacle
from .terrain import Track

NEAR_FIELD_M = (3.0, 12.0)
CORRIDOR_M = (1.0, 20.0)
OBSTACLE_RANGE_M = 40.0
RELEVANT_EDGE_M = 3.0
# what a world's labels/ hold, in its world.json (1: no obstacles_ahead; 2: with it; 3: only shown obstacles count,
# a blocked track's free side by room, impassable ground's own material): a world written before a change here is
# not reused as if it were current (wild_drive.demo.stale_world)
LABELS_FORMAT = 3
EXTRA_KEYS = (
    "obstacle_range_m",
    "obstacle_bearing_deg",
    "obstacle_index",
    "obstacles_ahead",
    "speed_mps",
    "arc_length_m",
    "lateral_offset_m",
    "suggested_action",
)


def direction_bin(bearing_deg: float) -> str:
    b = abs(bearing_deg)
    if b < 10:
        return "front"
    side = "left" if bearing_deg > 0 else "right"
    return f"front_{side}" if b < 35 else side


def distance_bin(range_m: float) -> str:
    return "near" if range_m < 10 else "mid" if range_m < 25 else "far"


def location_bins(x: float, y: float) -> dict[str, str]:
    """The ``obstacle_direction`` / ``obstacle_distance`` answers of an obstacle at vehicle-frame ``(x, y)``, taking
    the bearing and the range from that point; NaN -> "none" for both."""
    if np.isnan(x) or np.isnan(y):
        return {"obstacle_direction": "none", "obstacle_distance": "none"}
    return {
        "obstacle_direction": direction_bin(float(bearing(np.array([x, y])))),
        "obstacle_distance": distance_bin(float(np.hypot(x, y))),
    }


def to_vehicle(pose: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(…, 2) world xy -> (…, 2) vehicle xy (ground-plane approximation)."""
    R, t = pose[:3, :3], pose[:3, 3]
    rel = np.concatenate([np.asarray(xy) - t[:2], np.zeros(np.shape(xy)[:-1] + (1,))], -1)
    return (rel @ R)[..., :2]


def bearing(v_xy: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(-v_xy[..., 0], v_xy[..., 1]))


def terrain_labels(
    track: Track, s: float, impassable_from: float | None, impassable_material: str = "mud"
) -> tuple[str, str]:
    samples = np.arange(s + NEAR_FIELD_M[0], s + NEAR_FIELD_M[1], 0.5)
    pairs = [(track.segment_at(x).material, track.segment_at(x).difficulty) for x in samples]
    if impassable_from is not None:
        imp = samples >= impassable_from
        if imp.mean() >= 0.5:
            return impassable_material, "impassable"
    values, counts = np.unique(np.array(pairs), axis=0, return_counts=True)
    material, difficulty = values[counts.argmax()]
    return str(material), str(difficulty)


def obstacles_ahead(
    obstacles: list[Obstacle], track: Track, s: float, pose: np.ndarray, shown: set[int] | None = None
) -> list[dict]:
    """Every obstacle ahead (centre in front, bearing within +-90 deg, footprint within 40 m, not passed) with its
    ``role`` under the rules of :func:`obstacle_labels`: ``corridor`` (a part below 2 m on the track's lateral span),
    ``beside`` (one within 3 m of the track edge), ``off`` (neither, or not in ``shown`` when that is given: it does
    not count). Keys: ``obstacle`` (the
    :class:`Obstacle`), ``range_m`` (to the footprint), ``bearing_deg``, ``xy`` (vehicle-frame centre), ``role``."""
    half = track.width / 2
    ahead = []
    for ob in obstacles:
        fp = ob.footprint
        centre_v = to_vehicle(pose, ob.xy)
        if fp[:, 1].max() < s or centre_v[1] <= 0:
            continue
        corners = np.array(
            [
                track.point(fp[:, 0], fp[:, 2]),
                track.point(fp[:, 1], fp[:, 3]),
                track.point(fp[:, 0], fp[:, 3]),
                track.point(fp[:, 1], fp[:, 2]),
            ]
        ).reshape(-1, 2)
        rng_m = float(max(0.5, np.linalg.norm(to_vehicle(pose, corners), axis=1).min()))
        b = float(bearing(centre_v))
        if rng_m > OBSTACLE_RANGE_M or abs(b) > 90:
            continue
        low = fp[fp[:, 4] < 2.0]  # what stands on the ground: trunks, not crowns overhanging the track
        near_track = (np.minimum(np.abs(low[:, 2]), np.abs(low[:, 3])) <= half + RELEVANT_EDGE_M) | (
            (low[:, 2] < 0) & (low[:, 3] > 0)
        )
        on_corridor = bool(((fp[:, 3] > -half) & (fp[:, 2] < half) & (fp[:, 4] < 2.0)).any())
        role = (
            "off"
            if not near_track.any() or (shown is not None and ob.index not in shown)
            else "corridor"
            if on_corridor
            else "beside"
        )
        ahead.append({"obstacle": ob, "range_m": rng_m, "bearing_deg": b, "xy": centre_v, "role": role})
    return ahead


def obstacle_labels(
    obstacles: list[Obstacle], track: Track, s: float, pose: np.ndarray, shown: set[int] | None = None
) -> dict:
    ahead = obstacles_ahead(obstacles, track, s, pose, shown)
    relevant = [a for a in ahead if a["role"] != "off"]
    objects = {
        "obstacles_ahead": [
            {
                "class": a["obstacle"].cls,
                "x": round(float(a["xy"][0]), 2),
                "y": round(float(a["xy"][1]), 2),
                "range_m": round(a["range_m"], 2),
                "role": a["role"],
            }
            for a in ahead
        ]
    }
    if not relevant:
        return {
            "obstacle": "none",
            "obstacle_direction": "none",
            "obstacle_distance": "none",
            "obstacle_range_m": None,
            "obstacle_bearing_deg": None,
            "obstacle_index": None,
            **objects,
        }
    best = min(relevant, key=lambda a: (a["role"] != "corridor", a["range_m"]))  # the corridor first, else the nearest
    ob, rng_m, b = best["obstacle"], best["range_m"], best["bearing_deg"]
    return {
        "obstacle": ob.cls,
        "obstacle_direction": direction_bin(b),
        "obstacle_distance": distance_bin(rng_m),
        "obstacle_range_m": round(rng_m, 2),
        "obstacle_bearing_deg": round(b, 1),
        "obstacle_index": ob.index,
        **objects,
    }


def roomier_side(obstacles: list[Obstacle], s0: float, s1: float, edge: float) -> str:
    """The side on which the obstacles blocking the corridor (|d| <= edge over [s0, s1]) end sooner: the shorter way
    around, from the whole lateral extent of their parts below 2 m (a row of pedestrians or a trunk may reach past
    the corridor's edge)."""
    lows = [ob.low_footprint() for ob in obstacles]
    on = [
        fp
        for fp in lows
        if len(fp) and ((fp[:, 1] >= s0) & (fp[:, 0] <= s1) & (fp[:, 3] >= -edge) & (fp[:, 2] <= edge)).any()
    ]
    low = np.concatenate(on)
    return shorter_way_round(float(low[:, 2].min()), float(low[:, 3].max()), edge)


def shorter_way_round(lo: float, hi: float, edge: float) -> str:
    """Of blockers spanning the lateral offsets [lo, hi] (left positive), the side whose end is nearer the corridor's
    edge at +-``edge``: where the room beside them is the larger (or the overhang the smaller)."""
    return "left" if edge - hi > lo + edge else "right"


def drivable_labels(
    obstacles: list[Obstacle], track: Track, s: float, pose: np.ndarray, impassable_from: float | None
) -> tuple[str, str]:
    half = track.width / 2
    s0, s1 = s + CORRIDOR_M[0], s + CORRIDOR_M[1]
    intervals = blocking_intervals(obstacles, s0, s1, half)
    on_track = intervals[(intervals[:, 1] > -half) & (intervals[:, 0] < half)] if len(intervals) else intervals
    if impassable_from is not None and impassable_from <= s1:
        turn = track.heading_at(s + 20.0) - track.heading_at(s)
        return "blocked", "left" if turn > 0 else "right"  # terrain block: the side the track bends to
    if len(on_track) == 0:
        ahead = to_vehicle(pose, track.point(s + 15.0))
        return "clear", direction_bin(float(bearing(ahead)))
    gaps = [g for g in free_gaps(intervals, -half - SHOULDER_M, half + SHOULDER_M) if g[1] - g[0] >= MIN_GAP_M]
    if not gaps:
        return "blocked", roomier_side(obstacles, s0, s1, half + SHOULDER_M)
    blockers = [
        ob
        for ob in obstacles
        if ob.role in ("partial", "block")
        and ob.low_footprint()[:, 1].max() >= s0
        and ob.low_footprint()[:, 0].min() <= s1
    ] or obstacles
    nearest = min(blockers, key=lambda ob: abs(ob.s - s))
    a, b = max(gaps, key=lambda g: g[1] - g[0])
    target = to_vehicle(pose, track.point(max(nearest.s, s + 5.0), (a + b) / 2))
    return "partially_blocked", direction_bin(float(bearing(target)))


def suggested_action(poses: np.ndarray, k: int, horizon: int) -> str:
    """Coarse action of the next ``horizon`` ticks: stop / turn by heading change / straight."""
    end = min(len(poses) - 1, k + horizon)
    return action_of_move(to_vehicle(poses[k], poses[end, :2, 3]))


def action_of_move(move: np.ndarray) -> str:
    """The action of a vehicle-frame displacement ``(2,)``: stop under 2 m, a turn beyond 8 degrees, else straight."""
    if np.linalg.norm(move) < 2.0:
        return "stop"
    b = float(bearing(move))
    return "turn_left" if b > 8 else "turn_right" if b < -8 else "go_straight"


def frame_labels(
    *,
    weather: str,
    illumination: str,
    track: Track,
    obstacles: list[Obstacle],
    s: float,
    d: float,
    v: float,
    poses: np.ndarray,
    k: int,
    impassable_from: float | None,
    impassable_material: str = "mud",
    shown: set[int] | None = None,
) -> dict:
    """A frame's labels; ``shown``: the obstacles its sensors show (None: every obstacle counts)."""
    pose = poses[k]
    terrain, difficulty = terrain_labels(track, s, impassable_from, impassable_material)
    availability, free_space = drivable_labels(obstacles, track, s, pose, impassable_from)
    labels = {
        "weather": weather,
        "illumination": illumination,
        "availability": availability,
        "free_space": free_space,
        "terrain": terrain,
        "difficulty": difficulty,
    }
    labels.update(obstacle_labels(obstacles, track, s, pose, shown))
    labels.update(
        {
            "speed_mps": round(float(v), 3),
            "arc_length_m": round(float(s), 2),
            "lateral_offset_m": round(float(d), 3),
            "suggested_action": suggested_action(poses, k, 50),
        }
    )
    return labels
