"""Warnings of the real clients' checkers (Gymnasium's ``check_env``, PettingZoo's test suite),
recorded, never filtered, and compared with exact allow-lists: each allowed message is listed
here with the reason it is expected. A checker reports most of its findings as warnings, so a
test that hides them cannot fail on them."""

from __future__ import annotations

import re
import warnings
from collections.abc import Callable

_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def warnings_of(fn: Callable, *args, **kwargs) -> set[str]:
    """Run ``fn`` and return every warning it emitted as ``"Category: message"`` (terminal
    colour codes removed)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn(*args, **kwargs)
    return {f"{w.category.__name__}: {_ANSI.sub('', str(w.message))}" for w in caught}


#: Gymnasium's advice on the AV's action box ([-6, 3] x [-1.5, 1.5]): physical units by design;
#: the SB3 adapter rescales to the unit box.
GYM_ASYMMETRIC_BOX = (
    "UserWarning: WARN: For Box action spaces, we recommend using a symmetric and normalized "
    "space (range=[-1, 1] or [0, 1]). See "
    "https://stable-baselines3.readthedocs.io/en/master/guide/rl_tips.html for more information.")
#: check_env on an env made without ``gymnasium.make`` cannot try the other render modes.
GYM_NO_SPEC = (
    "UserWarning: WARN: Not able to test alternative render modes due to the environment not "
    "having a spec. Try instantiating the environment through `gymnasium.make`")

#: api_test's checks that every agent has the same spaces: the AVs and human ramp drivers (2-D
#: action, the AV observation) and the MVs (1-D action, the MV observation) differ by design.
PZ_HETEROGENEOUS_AGENTS = frozenset({
    "UserWarning: Agents have different observation space sizes",
    "UserWarning: Agents have different action space sizes",
    "UserWarning: Observations are different shapes",
})
#: parallel_api_test expects every possible agent to end terminated or truncated; in the random
#: family an episode has 3..11 agents out of the 11 possible_agents, and the MVs an episode did
#: not spawn never terminate (PettingZoo: possible_agents = every agent that *could* appear).
PZ_UNSPAWNED_AGENTS = ("UserWarning: No agents present but not all possible_agents are "
                       "terminated or truncated")


def assert_only(emitted: set[str], allowed: set[str] | frozenset[str]) -> None:
    """Every emitted warning is on the allow-list (exact strings)."""
    unexpected = sorted(set(emitted) - set(allowed))
    assert not unexpected, f"unexpected checker warnings: {unexpected}"

#: api_test's notice for an all-zero observation: the fixed roster's absent vehicles (not yet
#: arrived, gone, or an unused slot of the random family) observe zeros by definition.
PZ_ABSENT_AGENT_ZERO_OBS = "UserWarning: Observation numpy array is all zeros."
