import os

os.environ.setdefault("MPLBACKEND", "Agg")

# Hypothesis profiles (tests/test_properties.py): the default keeps the property tests
# fast in the default suite; HYPOTHESIS_PROFILE=long runs many more examples.
try:
    from hypothesis import settings as _hyp_settings

    _hyp_settings.register_profile("default", max_examples=150, deadline=None)
    _hyp_settings.register_profile("long", max_examples=3000, deadline=None)
    _hyp_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
except ImportError:  # pragma: no cover - hypothesis is in the test extra
    pass
