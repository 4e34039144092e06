"""The driving-suggestion vocabulary (paper section IV-A): K-means on 10 s futures, mapped to actions.

Input futures are ego-frame points (N, F, 2) at ``step_s, 2 step_s, ..., F step_s`` (X right,
Y forward) with a validity mask (N, F).

Geometric rule (``geometric_action``), applied to a K-means centre or, for a frame without the
full future, to that frame's own longest available horizon:

1. the endpoint e is the last valid point and H its horizon (seconds);
2. ``|e| / H < stop_speed`` (mean speed below ``stop_speed`` m/s) -> ``stop``;
3. else the endpoint bearing ``atan2(e_x, e_y)`` (degrees, positive to the right):
   ``> turn_angle_deg`` -> ``turn_right``, ``< -turn_angle_deg`` -> ``turn_left``;
4. else ``go_straight``.

A frame with no valid future point at all (the last frame of a sequence) is ``stop`` by rule 2
with a zero-length future (documented as ``action_source = "none"`` in the manifest).

Frames with the full future are assigned to the nearest centre (Euclidean on the vectorised
future) and take that centre's action (``action_source = "kmeans"``); the others use the rule
(``action_source = "rule"``). Centres and mapping are saved in the metadata and reused.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wild_drive.batch import ACTIONS


@dataclass(frozen=True)
class ActionRule:
    stop_speed: float = 0.5  # m/s mean speed over the horizon below which the action is stop
    turn_angle_deg: float = 12.0  # endpoint bearing beyond which the action is a turn

    def __call__(self, endpoint: np.ndarray, horizon_s: np.ndarray) -> np.ndarray:
        """Vectorised rule: endpoints (N, 2), horizons (N,) seconds -> action indices (N,)."""
        endpoint = np.atleast_2d(np.asarray(endpoint, dtype=float))
        horizon_s = np.broadcast_to(np.asarray(horizon_s, dtype=float), endpoint.shape[:1])
        dist = np.linalg.norm(endpoint, axis=1)
        speed = np.where(horizon_s > 0, dist / np.where(horizon_s > 0, horizon_s, 1.0), 0.0)
        bearing = np.degrees(np.arctan2(endpoint[:, 0], endpoint[:, 1]))
        action = np.full(len(endpoint), ACTIONS.index("go_straight"))
        action[bearing > self.turn_angle_deg] = ACTIONS.index("turn_right")
        action[bearing < -self.turn_angle_deg] = ACTIONS.index("turn_left")
        action[speed < self.stop_speed] = ACTIONS.index("stop")
        return action


def longest_horizon(future: np.ndarray, mask: np.ndarray, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The last valid point (N, 2) of each future and its horizon (N,) seconds (0 and 0 if none)."""
    mask = np.asarray(mask, dtype=bool)
    count = mask.sum(axis=1)  # (N,)
    last = np.clip(count - 1, 0, None)
    endpoint = np.asarray(future)[np.arange(len(future)), last]  # (N, 2)
    endpoint = np.where((count > 0)[:, None], endpoint, 0.0)
    return endpoint, count * step_s


def geometric_action(
    future: np.ndarray, mask: np.ndarray, step_s: float, rule: ActionRule = ActionRule()
) -> np.ndarray:
    """Rule-based action indices (N,) from each future's longest available horizon."""
    endpoint, horizon = longest_horizon(future, mask, step_s)
    return rule(endpoint, horizon)


@dataclass
class ActionVocabulary:
    """K-means centres (K, F, 2) of full futures plus the action of each centre."""

    centres: np.ndarray
    centre_actions: np.ndarray  # (K,) indices into ACTIONS
    step_s: float
    rule: ActionRule = field(default_factory=ActionRule)

    @classmethod
    def fit(
        cls, futures: np.ndarray, *, step_s: float, k: int = 16, seed: int = 0, rule: ActionRule = ActionRule()
    ) -> "ActionVocabulary":
        """K-means on full futures (N, F, 2); K is capped at the number of distinct futures."""
        from sklearn.cluster import KMeans

        futures = np.asarray(futures, dtype=float)
        if futures.ndim != 3 or futures.shape[-1] != 2 or len(futures) == 0:
            raise ValueError(f"ActionVocabulary.fit needs full futures (N>0, F, 2), got {futures.shape}")
        flat = futures.reshape(len(futures), -1)
        k = int(min(k, len(np.unique(flat.round(6), axis=0))))
        km = KMeans(n_clusters=k, n_init=10, random_state=seed).fit(flat)
        centres = km.cluster_centers_.reshape(k, *futures.shape[1:])
        horizon = np.full(k, futures.shape[1] * step_s)
        return cls(centres=centres, centre_actions=rule(centres[:, -1], horizon), step_s=step_s, rule=rule)

    def assign(self, future: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Action indices (N,) and whether each came from a centre (N,) bool (else the rule)."""
        future = np.asarray(future, dtype=float)
        mask = np.asarray(mask, dtype=bool)
        full = mask.all(axis=1) & (len(self.centres) > 0)
        action = geometric_action(future, mask, self.step_s, self.rule)
        if full.any():
            flat = future[full].reshape(int(full.sum()), -1)
            dist = ((flat[:, None, :] - self.centres.reshape(len(self.centres), -1)[None]) ** 2).sum(-1)  # (n, K)
            action[full] = self.centre_actions[dist.argmin(axis=1)]
        return action, full

    def to_dict(self) -> dict:
        return {
            "centres": self.centres.round(4).tolist(),
            "centre_actions": [ACTIONS[i] for i in self.centre_actions],
            "step_s": self.step_s,
            "future_steps": int(self.centres.shape[1]),
            "rule": {"stop_speed": self.rule.stop_speed, "turn_angle_deg": self.rule.turn_angle_deg},
        }

    @classmethod
    def rule_only(cls, *, step_s: float, future_steps: int, rule: ActionRule = ActionRule()) -> "ActionVocabulary":
        """No centres (no training frame had a full future): every frame takes the geometric rule."""
        return cls(
            centres=np.zeros((0, future_steps, 2)), centre_actions=np.zeros(0, dtype=int), step_s=step_s, rule=rule
        )

    @classmethod
    def from_dict(cls, spec: dict) -> "ActionVocabulary":
        return cls(
            centres=np.asarray(spec["centres"], dtype=float).reshape(-1, int(spec.get("future_steps", 1)), 2),
            centre_actions=np.asarray([ACTIONS.index(a) for a in spec["centre_actions"]]),
            step_s=float(spec["step_s"]),
            rule=ActionRule(**spec["rule"]),
        )
