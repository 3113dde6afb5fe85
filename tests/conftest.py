import os

os.environ.setdefault("MPLBACKEND", "Agg")

# Hypothesis profiles (tests/test_properties.py): the default keeps the property tests
# fast in the default suite; HYPOTHESIS_PROFILE=long runs many more examples.
try:
    from hypothesis import settings as _hyp_settings

    # the default profile is derandomized: the same examples on every run (a CI run is
    # reproducible); the long profile explores new ones each time
    _hyp_settings.register_profile("default", max_examples=150, deadline=None, derandomize=True)
    _hyp_settings.register_profile("long", max_examples=3000, deadline=None)
    _hyp_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
except ImportError:  # pragma: no cover - hypothesis is in the test extra
    pass


def pytest_configure(config):
    """Compile (or load from numba's disk cache) the engine's fused step once, in the
    main pytest process, before any xdist worker or Dask worker starts: on a fresh clone
    they would otherwise all compile the same kernels at the same time."""
    if hasattr(config, "workerinput"):          # an xdist worker: the main process did it
        return
    try:
        from mmctl.sim.engine import simulate
        from mmctl.sim.scenario import load_scenario
        simulate(load_scenario("paper"), duration=0.002, progress=False)
    except Exception:  # pragma: no cover - the tests themselves will report it
        pass
