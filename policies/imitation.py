"""A learned, parameter-shared AV policy for inflow traffic: a network that imitates the EGT
planner (DAgger on the inflow vector env), run in NumPy alone.

Trained by ``benchmarks/train_imitation.py`` (torch, optional extra ``rl``): every AV of every
row of :class:`merge_marl.envs.traffic_vector.MergeTrafficVectorEnv` on the four inflow presets
had a shadow ``egt`` planner whose action on the AV's observation was the label; round 0 the
planner drove, every later round the network trained so far drove and the planner only labelled
(DAgger), the network refitted on all the rounds' data. One network serves every AV, each on
its own observation (60 floats, the merge_v2 AV layout of :mod:`merge_marl.sim.observation`).
The training facts (rounds, samples, wall time, seed, library versions) are stored in the
weights file and returned by :func:`training_facts`; docs/rl.md has the curve and the
evaluation.

Inference, exactly the training network's: ``x = clip((obs - mean) / sqrt(var + eps), -10,
10)``; two tanh layers of 64; ``tanh`` of the linear output is the action in the unit box,
mapped onto the AV's action box by :func:`merge_marl.sim.road.scale_action` (``[-6, 3]``
m/s^2, ``[-1.5, 1.5]`` m/s). The forward pass is :mod:`merge_marl.policies.ppo`'s (the same
weights layout). No torch at run time; weights in ``imitation_egt_weights.npz`` beside this
module.

``dagger-egt-single`` (:class:`SingleAVImitationPolicy`) is the same method on the single-AV
families (S1, S2, S3 and the random family), weights ``imitation_egt_single_weights.npz``.

It is memoryless: EGT's online style estimate, probing phase and MPC plan are not in its
input, only what one observation shows.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from merge_marl.policies.ppo import PPOPolicy
from merge_marl.policies.ppo import training_facts as _facts

WEIGHTS = Path(__file__).with_name("imitation_egt_weights.npz")


def training_facts(path: str | Path = WEIGHTS) -> dict[str, Any]:
    """The training budget and setup stored with the weights (train_imitation.py's facts)."""
    return _facts(path)


class ImitationPolicy(PPOPolicy):
    """AV policy: the shipped imitation network (module docstring), deterministic; the input
    checks and the inference are :class:`merge_marl.policies.ppo.PPOPolicy`'s."""

    description = "a network imitating EGT (DAgger on the inflow vector env), NumPy inference"

    def __init__(self, weights: str | Path = WEIGHTS) -> None:
        super().__init__(weights)
        if not self._net["squash"]:
            raise ValueError(f"{weights} is not an imitation network (no tanh output)")


#: The Table II and random families' network (``benchmarks/train_imitation.py --scenarios
#: S1,S2,S3,random --max-cycles 300 --seed 958000 --name imitation_egt_single``).
WEIGHTS_SINGLE = Path(__file__).with_name("imitation_egt_single_weights.npz")


class SingleAVImitationPolicy(ImitationPolicy):
    """AV policy: the imitation network trained on the single-AV families (S1, S2, S3 and the
    random family; the same method and inference as :class:`ImitationPolicy`)."""

    description = ("a network imitating EGT on the Table II and random families (DAgger on "
                   "the vector env), NumPy inference")

    def __init__(self, weights: str | Path = WEIGHTS_SINGLE) -> None:
        super().__init__(weights)
