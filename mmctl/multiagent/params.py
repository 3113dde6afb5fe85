"""The observer's parameter declaration (:mod:`mmctl._params`), apart from the class
(:mod:`mmctl.multiagent.observer`, which re-exports it) so that its kernel module
(:mod:`mmctl.multiagent.kernels`) generates its slots from it without an import cycle.
"""
from __future__ import annotations

from dataclasses import dataclass

from .._params import OneOf, Params, param, positive

__all__ = ["ObserverParams", "H_LAWS"]

H_LAWS = ("closed", "coupled")


@dataclass(frozen=True)
class ObserverParams(Params):
    """Observer gains g1..g4 > 0 (Table 3: 5, 4, 7, 8) and the ḣ-law form.

    ``h_law='closed'``: ḣ_i = ḣ_0 − g4 (h_i − h_0); ``'coupled'``: solve eq. 8 as
    the linear system 𝓗 ḣ = −g4 𝓗 (h − 1 h_0) + B 1 ḣ_0. Both give the same ḣ.
    """

    g1: float = param(5.0, check=positive, unit="1/s", doc="position consensus gain (eq. 6)")
    g2: float = param(4.0, check=positive, unit="1/s²", doc="position gain of the v law (eq. 7)")
    g3: float = param(7.0, check=positive, unit="1/s", doc="velocity consensus gain (eq. 7)")
    g4: float = param(8.0, check=positive, unit="1/s", doc="gain of the ḣ law (eq. 8)")
    h_law: str = param("closed", check=OneOf(H_LAWS),
                       doc="eq. 8 resolved (\"closed\") or solved as the paper writes it "
                           "(\"coupled\")")
