"""Table 2 of the paper: the seven follower arms R-1 .. R-7, as data.

Each arm is a planar two-link manipulator. ``J1, J2`` are the link inertias about the
centre of mass (z axis, kg m^2), ``m1, m2`` the masses (kg), ``r1, r2`` the link
lengths (m) and ``ra1, ra2`` the centre-of-mass distances from each link's joint
along the link (m). They enter the closed-form model of eq. 64 through

    P1 = J1 + m1 ra1^2 + m2 r1^2 + J2 + m2 ra2^2,  P2 = m2 r1 ra2,  P3 = J2 + m2 ra2^2.

The table is kept exactly as printed, including the centres of mass that lie beyond
the end of their link (e.g. R-1: r1 = 1.7 m but ra1 = 2.2 m); see
``docs/notes/models.md``. ``r2`` does not enter the dynamics (only the drawing and the
tool frame).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

from .. import _checks
from ..errors import ModelError, ParameterError

__all__ = ["ArmParams", "TABLE2", "TABLE2_NAMES", "get_params"]


@dataclass(frozen=True)
class ArmParams:
    """Parameters of one planar two-link arm (one row of Table 2)."""

    name: str
    J1: float
    J2: float
    m1: float
    m2: float
    r1: float
    r2: float
    ra1: float
    ra2: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ParameterError(f"ArmParams.name must be a non-empty string, got {self.name!r}")
        for f in fields(self):
            if f.name != "name":
                _checks.positive("ArmParams", f.name, getattr(self, f.name))

    # eq. 64 lumped parameters -------------------------------------------------
    @property
    def P1(self) -> float:
        """P1 = J1 + m1 ra1^2 + m2 r1^2 + J2 + m2 ra2^2 (eq. 64)."""
        return (self.J1 + self.m1 * self.ra1 ** 2 + self.m2 * self.r1 ** 2
                + self.J2 + self.m2 * self.ra2 ** 2)

    @property
    def P2(self) -> float:
        """P2 = m2 r1 ra2 (eq. 64)."""
        return self.m2 * self.r1 * self.ra2

    @property
    def P3(self) -> float:
        """P3 = J2 + m2 ra2^2 (eq. 64)."""
        return self.J2 + self.m2 * self.ra2 ** 2

    @property
    def com_beyond_link_end(self) -> tuple[bool, bool]:
        """(ra1 > r1, ra2 > r2): whether a centre of mass lies past its link's end."""
        return (self.ra1 > self.r1, self.ra2 > self.r2)


def _row(name: str, *values: float) -> ArmParams:
    return ArmParams(name, *values)


#: Table 2, verbatim: name -> ArmParams(J1, J2, m1, m2, r1, r2, ra1, ra2)
TABLE2: dict[str, ArmParams] = {p.name: p for p in (
    _row("R-1", 0.6, 0.8, 1.5, 2.0, 1.7, 1.5, 2.2, 2.8),
    _row("R-2", 0.5, 0.6, 1.1, 1.2, 1.8, 1.5, 2.2, 2.8),
    _row("R-3", 0.6, 0.7, 2.1, 2.0, 2.9, 2.3, 1.0, 0.8),
    _row("R-4", 0.8, 0.9, 2.0, 1.9, 2.6, 2.6, 1.3, 0.9),
    _row("R-5", 0.7, 0.8, 3.9, 3.0, 3.7, 3.4, 3.1, 3.8),
    _row("R-6", 0.5, 0.6, 3.2, 3.7, 3.8, 3.8, 3.4, 3.9),
    _row("R-7", 0.9, 0.9, 2.8, 2.1, 2.6, 2.8, 2.3, 1.8),
)}

#: the Table-2 names in order
TABLE2_NAMES: tuple[str, ...] = tuple(TABLE2)


def get_params(name: str) -> ArmParams:
    """The Table-2 row called ``name`` (``"R-1"`` .. ``"R-7"``).

    Raises :class:`mmctl.errors.ModelError` listing the known names otherwise.
    """
    try:
        return TABLE2[name]
    except (KeyError, TypeError):
        raise ModelError(
            f"unknown Table-2 arm {name!r}; known: {', '.join(TABLE2_NAMES)}") from None


# ---- gravity conventions (the arm models' default world gravity)
STANDARD_GRAVITY = 9.81
#: world gravity of a URDF arm (REP-103: z up)
URDF_GRAVITY = (0.0, 0.0, -STANDARD_GRAVITY)
#: world gravity of a Table-2 arm: its joints are about z, so it moves in the x-y
#: plane, which is taken as vertical with y up
TABLE2_GRAVITY = (0.0, -STANDARD_GRAVITY, 0.0)
