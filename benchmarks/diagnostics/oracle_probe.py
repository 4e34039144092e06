"""Can the sensors show each caption slot? An oracle probe on what the synthetic world's sensors recorded.

Re-renders the frames of a world (``--preset``, ``--seed``: the same sequences from their seeds) and answers every
slot from the sensor data alone, with perfect per-return and per-pixel semantics (which obstacle, which ground
material a LiDAR return or a camera pixel hit): the oracle a perfect perception stack would be. Its answers are
compared with the world's labels, per slot, on ``--split``:

- weather, illumination: an RBF support-vector classifier on image statistics (mean / spread of each channel, top and bottom
  halves) and LiDAR statistics (returns, far returns, clutter share), fitted on every ``--train-stride``-th frame of
  the training split;
- terrain, difficulty: the most frequent (material, difficulty) under the LiDAR's ground returns on the track 3-12 m
  ahead (the label rule's corridor), the ground material read where the returns landed;
- obstacle slots: the label rule (:func:`wild_drive.synth.labels.obstacle_labels`) over the obstacles that the
  sensors show (:func:`wild_drive.synth.visibility.shown_obstacles`);
- availability, free space: the label rule over the seen obstacles, a blocked track's free side taken from the LiDAR
  returns on the blockers (the side on which their low returns end sooner);
- action: the course the motion rule plans over the seen scene (the track, swerving around seen partial obstacles)
  for the next 5 s at the current speed, cut at the stop point in front of a seen block or impassable ground, under
  the label's thresholds (2 m, 8 deg).

    .venv/bin/python benchmarks/diagnostics/oracle_probe.py [--preset mini] [--seed 0] [--split testing]
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

SLOT_ORDER = (
    "weather",
    "illumination",
    "availability",
    "free_space",
    "terrain",
    "difficulty",
    "obstacle",
    "obstacle_direction",
    "obstacle_distance",
    "action",
)
LABEL_KEYS = {"action": "suggested_action"}  # the world's labels/<ts>.json name for the slot (the builder maps it)


def track_coords(track, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) arc length and (N,) lateral offset (left positive) of world points, from the nearest centreline sample."""
    i = np.argmin(((track.xy[None, :, :] - xy[:, None, :]) ** 2).sum(-1), axis=1)
    h = track.heading[i]
    rel = xy - track.xy[i]
    return track.s[i] + np.cos(h) * rel[:, 0] + np.sin(h) * rel[:, 1], -np.sin(h) * rel[:, 0] + np.cos(h) * rel[:, 1]


def lidar_world(scan, calib, pose: np.ndarray) -> np.ndarray:
    """(N, 3) world xyz of the scan's returns (the inverse of ``wild_drive.synth.lidar.scan``'s projection)."""
    R, t = pose[:3, :3], pose[:3, 3]
    return scan.points_raw[:, :3].astype(float) @ calib.lidar_R.T @ R.T + (R @ calib.lidar_T + t)


def condition_features(frame) -> np.ndarray:
    """Image statistics (per band of rows: each channel's mean, spread and 5 / 95 % quantiles; the mean absolute
    horizontal gradient, where streaks and flakes show; the darkest channel, where haze shows; blue over red and the
    saturation, where a blue sky and sunlit colour show) and LiDAR statistics
    (returns, far returns, clutter share)."""
    image = frame.camera.image.astype(float) / 255.0
    stats = []
    for band in np.array_split(image, 3, axis=0):
        for c in range(3):
            stats += [band[..., c].mean(), band[..., c].std(), *np.quantile(band[..., c], (0.05, 0.95))]
        stats += [
            np.abs(np.diff(band.mean(-1), axis=1)).mean(),
            band.min(-1).mean(),
            (band[..., 2] - band[..., 0]).mean(),
            (band.max(-1) - band.min(-1)).mean(),
        ]
    pts = frame.lidar.points_raw[:, :3]
    rng_m = np.linalg.norm(pts, axis=1)
    lidar = [len(pts) / 1e4, (rng_m > 30).mean() if len(pts) else 0.0, (frame.lidar.obstacle == -2).mean()]
    return np.array(stats + lidar)


def terrain_answer(seq, frame, s: float, world_xyz: np.ndarray) -> tuple[str, str] | None:
    from wild_drive.synth.materials import MATERIALS

    ground = frame.lidar.obstacle == -1
    ps, pd = track_coords(seq.track, world_xyz[ground, :2])
    near = (ps >= s + 3.0) & (ps < s + 12.0) & (np.abs(pd) <= seq.track.width / 2)
    if not near.any():
        return None
    if seq.impassable_from is not None and (ps[near] >= seq.impassable_from).mean() >= 0.5:
        material = seq.hf.lookup("material", world_xyz[ground][near, 0], world_xyz[ground][near, 1]).astype(int)
        return MATERIALS[int(np.bincount(material).argmax())].name, "impassable"
    pairs = Counter(
        (seq.track.segment_at(float(x)).material, seq.track.segment_at(float(x)).difficulty) for x in ps[near]
    )
    return pairs.most_common(1)[0][0]


def blocked_side(seq, frame, s: float, world_xyz: np.ndarray, seen: set[int]) -> str | None:
    """The side with more room between the seen blocker's low returns and the corridor edge (None: no returns)."""
    from wild_drive.synth.labels import shorter_way_round
    from wild_drive.synth.motion import SHOULDER_M

    blockers = [ob.index for ob in seq.obstacles if ob.role in ("block", "partial") and ob.index in seen]
    hit = np.isin(frame.lidar.obstacle, blockers)
    if not hit.any():
        return None
    xyz = world_xyz[hit]
    ground_z = seq.hf.height(xyz[:, 0], xyz[:, 1])
    ps, pd = track_coords(seq.track, xyz[:, :2])
    half = seq.track.width / 2 + SHOULDER_M
    low = xyz[:, 2] - ground_z < 2.0
    on = low & (ps >= s + 1.0) & (ps <= s + 20.0) & (np.abs(pd) <= half)
    if not on.any():
        return None
    ids = frame.lidar.obstacle[hit]
    ends = low & np.isin(ids, np.unique(ids[on]))  # the whole extent of the blockers on the corridor
    return shorter_way_round(float(pd[ends].min()), float(pd[ends].max()), half)


def action_answer(seq, tick: int, seen: set[int], cfg) -> str:
    from wild_drive.synth.labels import action_of_move, to_vehicle
    from wild_drive.synth.motion import stop_point, swerve_plan

    ego = seq.ego
    s, v = float(ego.s[tick]), float(ego.v[tick])
    seen_list = [ob for ob in seq.obstacles if ob.index in seen]
    stop = stop_point(seq.track, seen_list, seq.impassable_from, cfg.stop_gap_m)
    end_s = s + v * 5.0
    if stop is not None:
        end_s = min(end_s, max(stop, s))
    end_d = float(np.interp(end_s, seq.track.s, swerve_plan(seq.track, seen_list)))
    return action_of_move(to_vehicle(ego.pose[tick], seq.track.point(end_s, end_d)))


def oracle(seq, frame, cfg) -> dict[str, str | None]:
    from wild_drive.synth.labels import drivable_labels, obstacle_labels
    from wild_drive.synth.visibility import shown_obstacles

    tick, spec = frame.tick, seq.spec
    s, pose = float(seq.ego.s[tick]), seq.ego.pose[tick]
    seen = shown_obstacles(frame.camera, frame.lidar, spec.weather, spec.illumination)
    seen_list = [ob for ob in seq.obstacles if ob.index in seen]
    world_xyz = lidar_world(frame.lidar, seq.calib, pose)
    answers: dict[str, str | None] = {
        k: v for k, v in obstacle_labels(seen_list, seq.track, s, pose).items() if k in SLOT_ORDER
    }
    availability, free_space = drivable_labels(seen_list, seq.track, s, pose, seq.impassable_from)
    if availability == "blocked" and seq.impassable_from is None:
        free_space = blocked_side(seq, frame, s, world_xyz, seen)
    answers.update(availability=availability, free_space=free_space, action=action_answer(seq, tick, seen, cfg))
    terrain = terrain_answer(seq, frame, s, world_xyz)
    answers["terrain"], answers["difficulty"] = terrain if terrain is not None else (None, None)
    return answers


def frames(cfg, seed: int, split: str, stride: int = 1):
    from wild_drive.synth import sequence_specs
    from wild_drive.synth.world import build_sequence, render_frame

    for spec in (s for s in sequence_specs(cfg, seed) if s.split == split):
        seq = build_sequence(spec, cfg.world)
        for tick in seq.frame_ticks[::stride]:
            yield seq, render_frame(seq, int(tick), cfg.world)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="mini")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--split", choices=("training", "validation", "testing"), default="testing")
    parser.add_argument(
        "--train-stride", type=int, default=4, help="every n-th training frame fits the condition probe"
    )
    parser.add_argument("--confusions", nargs="*", default=(), help="slots whose (label, oracle) disagreements to list")
    args = parser.parse_args()

    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    from wild_drive.synth.presets import load_config

    cfg = load_config(args.preset)
    train = [(condition_features(f), f.labels) for _, f in frames(cfg, args.seed, "training", args.train_stride)]
    x = np.stack([feat for feat, _ in train])
    probes = {
        slot: make_pipeline(StandardScaler(), SVC(C=10.0)).fit(x, [lab[slot] for _, lab in train])
        for slot in ("weather", "illumination")
    }
    right: Counter[str] = Counter()
    wrong: dict[str, Counter] = {slot: Counter() for slot in SLOT_ORDER}
    n = 0
    for seq, frame in frames(cfg, args.seed, args.split):
        answers = oracle(seq, frame, cfg.world)
        feat = condition_features(frame)[None]
        answers.update({slot: str(probe.predict(feat)[0]) for slot, probe in probes.items()})
        n += 1
        for slot in SLOT_ORDER:
            label = frame.labels[LABEL_KEYS.get(slot, slot)]
            if answers[slot] == label:
                right[slot] += 1
            else:
                wrong[slot][(label, answers[slot])] += 1
    print(f"{args.preset} world, seed {args.seed}, {args.split}: {n} frames; oracle agreement with the labels")
    for slot in SLOT_ORDER:
        print(f"  {slot:20s} {100 * right[slot] / n:6.1f} %")
    for slot in args.confusions:
        print(f"{slot}: (label, oracle) disagreements: {dict(wrong[slot].most_common())}")


if __name__ == "__main__":
    main()
