"""Property (issue 12 item 5, URDF part): a Table-2 URDF with a corrupted field either loads
as a valid model or raises one clean one-line MmctlError; never another exception.

Corruptions: any attribute value replaced (nan, inf, huge, negative, zero, empty, wrong
count, garbage text, random floats and strings), a non-PD or triangle-violating inertia,
reversed limits on a joint made revolute/prismatic, a deleted element, a renamed link.
``MMCTL_HYPOTHESIS_EXAMPLES`` sets the number of examples (default 150; e.g. 5000 for a
long run).
"""
from __future__ import annotations

import math
import os
import re
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmctl.errors import MmctlError
from mmctl.models import TABLE2_NAMES, ArmModel, table2_urdf_string
from mmctl.models.robot import ModelWarning

EXAMPLES = int(os.environ.get("MMCTL_HYPOTHESIS_EXAMPLES", "150"))
_ATTR = re.compile(r'(\w+)="([^"]*)"')
_BASE = {name: table2_urdf_string(name) for name in TABLE2_NAMES}

nasty_numbers = st.sampled_from([
    "nan", "NaN", "inf", "-inf", "+inf", "1e400", "-1e400", "1e308", "1e-320", "-1", "0",
    "-0", "", " ", "1 2", "1 2 3 4", "nan nan nan", "0 0 0", "abc", "1,0,0", "0x10",
    "1e", "--1", "∞", "1_000", "true", "None"])
random_floats = st.floats(allow_nan=True, allow_infinity=True).map(repr)
random_text = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12)
values = st.one_of(nasty_numbers, random_floats, random_text,
                   st.lists(random_floats, min_size=1, max_size=4).map(" ".join))


def _escape(v: str) -> str:
    return v.replace("&", "&amp;").replace("<", "&lt;").replace('"', "&quot;")


@st.composite
def corrupted_urdfs(draw):
    text = _BASE[draw(st.sampled_from(TABLE2_NAMES))]
    kind = draw(st.sampled_from(["attribute", "attribute", "attribute", "raw", "inertia",
                                 "limits", "delete", "rename"]))
    attrs = list(_ATTR.finditer(text))
    if kind in ("attribute", "raw"):
        m = draw(st.sampled_from(attrs))
        v = draw(values)
        v = _escape(v) if kind == "attribute" else v        # raw: may break the XML
        return text[:m.start(2)] + v + text[m.end(2):]
    if kind == "inertia":
        key = draw(st.sampled_from(["ixx", "ixy", "ixz", "iyy", "iyz", "izz"]))
        v = draw(st.sampled_from(["-1", "100", "1e6", "-1e-9", "0"]))
        return re.sub(rf'{key}="[^"]*"', f'{key}="{v}"', text, count=draw(st.integers(1, 2)))
    if kind == "limits":
        jtype = draw(st.sampled_from(["revolute", "prismatic"]))
        lo, hi = draw(st.tuples(random_floats, random_floats))
        eff = draw(st.sampled_from(["1", "0", "-1", "nan"]))
        limit = f'<limit lower="{lo}" upper="{hi}" effort="{eff}" velocity="1"/>'
        return text.replace('type="continuous">', f'type="{jtype}">{limit}', 1)
    if kind == "delete":
        tag = draw(st.sampled_from(["mass", "inertia", "origin", "axis", "parent", "child"]))
        return re.sub(rf"<{tag}\b[^>]*/>", "", text, count=1)
    name = draw(st.sampled_from(["link1", "link2", "base_link", "tool"]))
    return text.replace(f'link="{name}"', f'link="{draw(random_text).replace(chr(34), "")}"', 1)


@settings(max_examples=EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(corrupted_urdfs())
def test_corrupted_table2_urdf_is_a_clean_error_or_a_valid_model(text):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        try:
            arm = ArmModel.from_urdf(text)
        except MmctlError as exc:
            msg = str(exc)
            assert msg and "\n" not in msg, msg
            assert "Traceback" not in msg
            return
    # accepted: a usable model, finite and physically consistent
    assert arm.nv >= 1 and arm.nq == arm.nv
    q = np.zeros(arm.nq)
    M = arm.mass_matrix(q)
    assert np.all(np.isfinite(M)) and np.linalg.eigvalsh(M)[0] > 0
    assert np.all(np.isfinite(arm.default_gravity))
    assert np.all(np.isfinite(arm.effort_limit)) and np.all(arm.effort_limit > 0)
    assert math.isfinite(arm.total_mass) and arm.total_mass >= 0
    for inertia in arm.model.inertias:
        assert np.all(np.isfinite(inertia.lever)) and np.all(np.isfinite(inertia.inertia))


def test_an_implausible_link_mass_is_refused_in_one_line():
    """Found by the property test: a 3.2e25 kg link was accepted and its mass matrix was
    not numerically positive definite."""
    from mmctl.models import table2_urdf_string
    text = table2_urdf_string("R-4").replace('<mass value="1.9"/>',
                                             '<mass value="3.2202818441514582e+25"/>', 1)
    assert 'value="3.2202818441514582e+25"' in text
    with pytest.raises(MmctlError, match="more than 100000 kg") as exc:
        ArmModel.from_urdf(text)
    assert "\n" not in str(exc.value)
