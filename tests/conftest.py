"""Shared test set-up: headless matplotlib, no windows; deterministic property tests; the compiled
kernels' disk cache warmed once before the workers start; the acceptance tests' observed
rates."""

import os

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# Property tests draw the same examples on every run (same seed, same result: a CI run cannot
# fail on an input the previous one never tried); HYPOTHESIS_PROFILE=explore searches anew.
settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))


def _warm_compiled_kernels() -> None:
    """Compile (and write to Numba's disk cache) the kernels every family, the vector env and
    both driver models use, once, in this process: the pytest-xdist workers and the spawned
    sweep processes then load them instead of each compiling them again (on a fresh clone
    every process compiled its own, minutes of CPU in all)."""
    import numpy as np

    import merge_marl

    for scenario, policy in (("S1", "egt"), ("random", "pgame"), ("inflow-10", "egt")):
        merge_marl.run_episode(scenario, policy, 0, counterfactual=True, duration_s=3.0)
    merge_marl.run_episode("S3", "ramp-idm", 0, mv_model="v3", duration_s=3.0)
    env = merge_marl.vector_env(2, "S1")
    env.reset(seed=0)
    env.step(np.zeros((2, 2), np.float32))


def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the controller (or a run without xdist)
        _warm_compiled_kernels()


@pytest.fixture
def acceptance_report(request):
    """``acceptance_report(name, text)`` records a line of the "acceptance rates" summary
    printed after the run (docs/seeds.md). Kept on the test's report, so it reaches the
    summary from pytest-xdist workers too."""

    def report(name: str, text: str) -> None:
        request.node.user_properties.append(("acceptance", f"{name}: {text}"))

    return report


def pytest_terminal_summary(terminalreporter):
    lines = sorted({value for kind in ("passed", "failed")
                    for rep in terminalreporter.stats.get(kind, [])
                    if getattr(rep, "when", None) == "call"
                    for key, value in getattr(rep, "user_properties", ()) if key == "acceptance"})
    if lines:
        terminalreporter.section("acceptance rates on the acceptance seeds (docs/seeds.md)")
        for line in lines:
            terminalreporter.write_line(line)
