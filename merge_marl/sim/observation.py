"""Observation layouts (fixed, documented) and their batched builders and decoder.

Every agent observes a flat ``float32`` vector. Positions ``s`` are absolute, in m along the
vehicle's own lane with the merge point at 0 (the AV's ``s`` is its projected position on the
main road); speeds in m/s; accelerations in m/s^2 (the one applied in the last step).

**AV** (``av_k``; the layout of a human ramp driver's policy too), length ``10 + 5 * K``
(``K = AV_SLOTS = 10``)::

    0 s   1 v   2 a   3 y (lateral offset, m)   4 conv_remaining (m to the end of the
    convergence area)   5 merged (0/1)
    6 ramp_present  7 ramp_s  8 ramp_v  9 ramp_a  (merge_v2: the ramp vehicle that concerns
      it: before its merge, its ramp leader, the ramp vehicle directly ahead in the ramp lane;
      after, its challenger, the signalling ramp vehicle that would cut in ahead of it by the
      MV model's rule, :func:`merge_marl.sim.kernels.challenger`; zeros for none)
    then K slots, the nearest other vehicles occupying main lane 0, the lane it merges into,
    by |s_j - s_av| (MVs, and ramp vehicles that have merged), nearest first, each
    [present (0/1), id, s, v, a]; absent slots are all zero. ``id = kind * 100000 + number``:
    the MV number k of mv_k (kind 0), 100000 + k for av_k, 200000 + k for hv_k
    (:func:`slot_agent`).

**MV** (``mv_i``), length 37::

    0 s  1 v  2 a
    3 leader_present  4 leader_s  5 leader_v  6 leader_a      (vehicle ahead / behind in the
    7 follower_present 8 follower_s 9 follower_v 10 follower_a  lane(s) it occupies, the AV
                                                               counts once merged)
    11 av_s  12 av_v  13 av_a  14 av_y  15 av_signal  16 av_in_main
    17 lane (its centre lane, 0 = rightmost)  18 y (its lateral position, m)
    19 left_lane (the lane to its left exists)
    20 left_leader_present 21 left_leader_s 22 left_leader_v 23 left_leader_a
    24 left_follower_present 25 left_follower_s 26 left_follower_v 27 left_follower_a
    28 right_lane  29-32 right_leader_*  33-36 right_follower_*   (the same for its right)

The adjacent lanes are those beside its centre lane; their leader and follower are the nearest
vehicles ahead of and behind it that occupy that lane (a vehicle changing lanes occupies both,
:mod:`merge_marl.sim.world`). On one main lane fields 19-36 are zero.

The "AV" fields (11-16) are those of the ramp vehicle the MV reacts to, its *challenger*
(:func:`merge_marl.sim.kernels.challenger`: by motion and signal only, never by who drives;
with one ramp vehicle, as in the paper, that vehicle); zeros when there is no ramp vehicle.
``av_signal`` is its turn signal: on (1) while it has not yet merged. No field reveals a
driving style: planners work only from what their agent observes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from merge_marl import games
from merge_marl.sim import kernels
from merge_marl.sim.world import ID_STRIDE, KIND_NAMES, World

AV_SLOTS = 10
AV_EGO_FIELDS = ("s", "v", "a", "y", "conv_remaining", "merged", "ramp_present", "ramp_s",
                 "ramp_v", "ramp_a")
AV_SLOT_FIELDS = ("present", "id", "s", "v", "a")
AV_OBS_DIM = len(AV_EGO_FIELDS) + len(AV_SLOT_FIELDS) * AV_SLOTS

MV_FIELDS = (
    "s", "v", "a",
    "leader_present", "leader_s", "leader_v", "leader_a",
    "follower_present", "follower_s", "follower_v", "follower_a",
    "av_s", "av_v", "av_a", "av_y", "av_signal", "av_in_main",
    "lane", "y",
    "left_lane",
    "left_leader_present", "left_leader_s", "left_leader_v", "left_leader_a",
    "left_follower_present", "left_follower_s", "left_follower_v", "left_follower_a",
    "right_lane",
    "right_leader_present", "right_leader_s", "right_leader_v", "right_leader_a",
    "right_follower_present", "right_follower_s", "right_follower_v", "right_follower_a",
)
MV_OBS_DIM = len(MV_FIELDS)
MV_INDEX = {name: i for i, name in enumerate(MV_FIELDS)}
_MV_FLAGS = ("leader_present", "follower_present", "av_signal", "av_in_main", "left_lane",
             "left_leader_present", "left_follower_present", "right_lane",
             "right_leader_present", "right_follower_present")


def mv_observations(world: World, dtype: type = np.float64) -> np.ndarray:
    """``(B, N, MV_OBS_DIM)`` MV observations of every slot (ramp slots: zeros), computed in
    float64 and stored as ``dtype`` (float32: what the envs hand out, rounded to nearest)."""
    B, N = world.s.shape
    out = np.empty((B, N, MV_OBS_DIM), dtype=dtype)
    kernels.mv_observation_slots(world.s, world.v, world.a, world.y, world.active, world.ramp,
                                 world.merged, world.leader, world.follower, world.n_lanes,
                                 world.lane, world.lane_leader, world.lane_follower,
                                 np.arange(N, dtype=np.int64), games.V_MIN, out)
    return out


def av_observations(world: World, dtype: type = np.float64,
                    egos: np.ndarray | None = None) -> np.ndarray:
    """AV observations stored as ``dtype`` (see :func:`mv_observations`): of slot 0 (the
    Table II AV), ``(B, AV_OBS_DIM)``, or with ``egos`` ``(B, E)`` (slot indices, -1 for
    none: zeros) of those slots, ``(B, E, AV_OBS_DIM)``."""
    B = world.s.shape[0]
    ego = np.zeros((B, 1), dtype=np.int64) if egos is None else \
        np.ascontiguousarray(egos, dtype=np.int64)
    out = np.empty((B, ego.shape[1], AV_OBS_DIM), dtype=dtype)
    kernels.av_observations(world.s, world.v, world.a, world.y, world.active, world.ramp,
                            world.merged, world.kind, world.number, world.ramp_leader,
                            world.conv_length, ego, AV_SLOTS, games.V_MIN, out)
    return out[:, 0] if egos is None else out


def observer(world: World) -> Callable[..., tuple[np.ndarray, np.ndarray]]:
    """:func:`observations` bound to ``world``'s arrays, which the core updates in place and never
    replaces (the PettingZoo env's per-step call, without looking them up at every step):
    ``observe(egos, dtype=np.float64, mv_slots=None)``."""
    w = world
    arrays = (w.s, w.v, w.a, w.y, w.active, w.ramp, w.merged, w.leader, w.follower, w.n_lanes,
              w.lane, w.lane_leader, w.lane_follower, w.kind, w.number, w.ramp_leader,
              w.conv_length)
    B, N = w.s.shape
    every = np.arange(N, dtype=np.int64)

    def observe(egos: np.ndarray, dtype: type = np.float64,
                mv_slots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        slots = every if mv_slots is None else mv_slots
        mv = np.empty((B, slots.shape[0], MV_OBS_DIM), dtype=dtype)
        av = np.empty((B, egos.shape[1], AV_OBS_DIM), dtype=dtype)
        kernels.observations(*arrays, egos, AV_SLOTS, games.V_MIN, slots, mv, av)
        return mv, av

    return observe


def observations(world: World, egos: np.ndarray, dtype: type = np.float64,
                 mv_slots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Both layouts in one compiled call: ``(mv_observations(world, dtype), av_observations(world,
    dtype, egos))``; with ``mv_slots`` ``(K,)`` (C-contiguous int64) the first holds only those
    slots' MV observations, ``(B, K, MV_OBS_DIM)``, row ``q`` slot ``mv_slots[q]`` (none:
    ``K = 0``). ``egos`` ``(B, E)`` C-contiguous int64 slot indices (-1: zeros)."""
    return observer(world)(egos, dtype, mv_slots)


def slot_agent(obs_id: float) -> str:
    """The agent id an AV observation slot's ``id`` names (``7`` -> ``mv_7``, ``100002`` ->
    ``av_2``, ``200003`` -> ``hv_3``)."""
    kind, number = divmod(int(obs_id), ID_STRIDE)
    return f"{KIND_NAMES[kind]}_{number}"


def is_av(agent: str) -> bool:
    """True for an agent that observes the AV layout: an AV (``av_k``) or a human ramp driver
    (``hv_k``)."""
    return agent.startswith(("av_", "hv_"))


def decode(agent: str, obs: np.ndarray) -> dict[str, Any]:
    """The named view of one agent's observation.

    AV (and human ramp driver): the ego fields plus ``"mvs"``, a list of dicts (``id``,
    ``agent``, ``s``, ``v``, ``a``) of the present main-lane slots, nearest first. MV: a dict
    of :data:`MV_FIELDS` with booleans for the flags.
    """
    obs = np.asarray(obs, dtype=float)
    if is_av(agent):
        if obs.shape != (AV_OBS_DIM,):
            raise ValueError(f"AV observation must have shape ({AV_OBS_DIM},), got {obs.shape}")
        values = obs.tolist()
        view: dict[str, Any] = dict(zip(AV_EGO_FIELDS, values, strict=False))
        view["merged"] = values[5] > 0.5
        view["ramp_present"] = values[6] > 0.5
        width = len(AV_SLOT_FIELDS)
        rows = (values[j:j + width] for j in range(len(AV_EGO_FIELDS), AV_OBS_DIM, width))
        view["mvs"] = [
            {"id": int(r[1]), "agent": slot_agent(r[1]), "s": r[2], "v": r[3], "a": r[4]}
            for r in rows if r[0] > 0.5
        ]
        return view
    if agent.startswith("mv_"):
        if obs.shape != (MV_OBS_DIM,):
            raise ValueError(f"MV observation must have shape ({MV_OBS_DIM},), got {obs.shape}")
        view = dict(zip(MV_FIELDS, obs.tolist(), strict=True))
        for flag in _MV_FLAGS:
            view[flag] = view[flag] > 0.5
        view["lane"] = int(view["lane"])
        return view
    raise ValueError(f"unknown agent {agent!r}: expected 'av_<k>', 'hv_<k>' or 'mv_<k>'")


def av_observation(s: float, v: float, *, a: float = 0.0, y: float = 0.0,
                   conv_remaining: float = 100.0, merged: bool = False,
                   ramp_vehicle: tuple[float, float, float] | None = None,
                   mvs: Any = ()) -> np.ndarray:
    """One AV observation built by hand (float32, the layout above): ego ``s`` (m), ``v``
    (m/s), ``a`` (m/s^2), ``y`` (m), ``conv_remaining`` (m), ``merged``; ``ramp_vehicle`` =
    ``(s, v, a)`` (the ramp leader, or after the merge the challenger) or None; ``mvs`` =
    ``[(id, s, v), ...]`` or ``[(id, s, v, a), ...]`` in the first slots (at most
    ``AV_SLOTS``). For tests and for planners' own unit tests."""
    obs = np.zeros(AV_OBS_DIM, dtype=np.float32)
    obs[:6] = [s, v, a, y, conv_remaining, 1.0 if merged else 0.0]
    if ramp_vehicle is not None:
        obs[6:10] = [1.0, *ramp_vehicle]
    mvs = list(mvs)
    if len(mvs) > AV_SLOTS:
        raise ValueError(f"at most {AV_SLOTS} observed vehicles, got {len(mvs)}")
    base, width = len(AV_EGO_FIELDS), len(AV_SLOT_FIELDS)
    for k, row in enumerate(mvs):
        i, ms, mv, *rest = row
        obs[base + width * k: base + width * (k + 1)] = [1.0, i, ms, mv, rest[0] if rest else 0.0]
    return obs
