"""``ppo-social``: PPO on the social reward, fine-tuned from ``dagger-egt-single``, run in NumPy
alone.

Trained by ``benchmarks/train_ppo.py`` (Stable-Baselines3 PPO, optional extra ``rl``)::

    python benchmarks/train_ppo.py --reward social \\
        --social-weights '{"comfort": 1.0, "hard_braking": 5.0}' --squash --sde-sample-freq -1 \\
        --init-from policies/imitation_egt_single_weights.npz --init-log-std -4 \\
        --learning-rate 1e-5 --target-kl 0.02 --anchor 1.0 --critic-warmup 1000000 \\
        --steps 5000000 --seed 977000

* **Reward**: the env's ``reward="social"`` (docs/spec.md section 5), with a step outside a
  comfort bound costing 1.0 (more than any step of progress) and an MV's hard-braking event 5.
* **Start**: the policy of ``dagger-egt-single``, a network imitating EGT. Its observation
  statistics are kept.
* **Exploration**: gSDE with a tanh-squashed output and the exploration matrix drawn once a
  rollout, so the noise is a smooth function of the state. Noise drawn afresh every few steps
  is priced by the jerk terms.
* **Training**: the value network alone for the first 1M steps, then PPO with an anchor, one
  times the squared distance of the policy's mean action to its start's.
* **Data and budget**: S1, S2, S3 and the random family, 8 sub-envs each, training generators
  977000 + i, 6,012,928 env steps.

The facts (budget, seed, options, library versions) are stored in the weights file
(:func:`merge_marl.policies.ppo.training_facts`). It is run 16 of the twelve fine-tunes in
docs/rl.md (runs 5-16), chosen on development seeds by a rule fixed before the last two
were read; its fresh-seed evaluation is there too. Inference is
:class:`merge_marl.policies.ppo.PPOPolicy`'s: ``tanh`` of the network's output, mapped onto the
AV's action box. Weights are in ``ppo_social_weights.npz`` beside this module.
"""

from __future__ import annotations

from pathlib import Path

from merge_marl.policies.ppo import PPOPolicy

WEIGHTS = Path(__file__).with_name("ppo_social_weights.npz")


class PPOSocialPolicy(PPOPolicy):
    """AV policy: PPO on the social reward (module docstring), deterministic."""

    description = ("PPO (Stable-Baselines3) on the social reward, fine-tuned from an EGT "
                   "imitation network, NumPy inference")

    def __init__(self, weights: str | Path = WEIGHTS) -> None:
        super().__init__(weights)
