"""The environments: the PettingZoo parallel env (:mod:`.parallel`), the Gymnasium
single-agent and vector views (:mod:`.gym_env`) and the renderer (:mod:`.rendering`).

Importing this package is cheap; :func:`register_gymnasium` (called by ``import merge_marl``)
registers the Gymnasium id, whose classes load only when an env is made.
"""

from __future__ import annotations

#: Gymnasium id of the single-agent view (``gymnasium.make``) and the vector env
#: (``gymnasium.make_vec``).
GYM_ENV_ID = "merge_marl/MergeAV-v3"


def register_gymnasium() -> None:
    """Register :data:`GYM_ENV_ID` with Gymnasium (once; a no-op when it is registered)."""
    import gymnasium

    if GYM_ENV_ID not in gymnasium.registry:
        gymnasium.register(GYM_ENV_ID, entry_point="merge_marl.envs.gym_env:MergeAVEnv",
                           vector_entry_point="merge_marl.envs.gym_env:vector_env")
