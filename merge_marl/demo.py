"""`make demo`: one real S1 episode, constant-speed AV against reactive IDM traffic."""

from __future__ import annotations

import numpy as np

import merge_marl
from merge_marl.policies.constant_speed import ConstantSpeedPolicy
from merge_marl.policies.idm import IDMPolicy


def main() -> None:
    env = merge_marl.parallel_env("S1")
    obs, infos = env.reset(seed=0)
    mvs = {a: IDMPolicy(headway=h) for a, h in zip(env.agents[1:], env.instance.headway,
                                                   strict=True)}
    av = ConstantSpeedPolicy()
    for a, p in mvs.items():
        p.reset(a, 0)
    av.reset("av_0", 0)
    while env.agents:
        actions = {a: p.act(obs[a]) for a, p in mvs.items()}
        actions["av_0"] = av.act(obs["av_0"])
        obs, rewards, terms, truncs, infos = env.step(actions)
    info = infos["av_0"]
    print(f"S1 seed 0, constant-speed AV: steps={info['step']} merged={info['merged']} "
          f"collision={info['collision']} merge_failed={info['merge_failed']} "
          f"final MV speeds={np.round(env.world.v[0, 1:], 2).tolist()}")


if __name__ == "__main__":
    main()
