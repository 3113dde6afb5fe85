"""A hand-derived closed-form model of a 3-link planar arm, and its URDF.

Check the URDF against the closed form (or the closed form against the URDF)::

    mmctl validate examples/three_link.urdf --model examples/closed_form_3link.py:ThreeLinkPlanar

Regenerate the URDF from the parameters below (the committed file is this output)::

    python examples/closed_form_3link.py > examples/three_link.urdf

The arm: three revolute joints about z, link k of length l_k with its centre of mass at
lc_k along the link, mass m_k and moment of inertia I_k about its centre of mass (about
z). It moves in the vertical x-y plane, gravity g along -y (the URDF says so with
``<mmctl gravity="0 -9.81 0"/>``, the convention of mmctl's Table-2 arms). Nothing here
calls Pinocchio: every entry below was derived by hand.

Derivation. With phi_1 = q1, phi_2 = q1 + q2, phi_3 = q1 + q2 + q3, the centre of mass of
link k is at sum_{j<k} l_j (cos phi_j, sin phi_j) + lc_k (cos phi_k, sin phi_k), and
link k rotates at dphi_k. The kinetic energy 1/2 dq^T M dq gives, with c2 = cos q2,
c3 = cos q3, c23 = cos(q2 + q3) and the three coupling coefficients

    a = (m2 lc2 + m3 l2) l1,   b = m3 lc3 l1,   d = m3 lc3 l2,

    M11 = I1 + I2 + I3 + m1 lc1^2 + m2 (l1^2 + lc2^2) + m3 (l1^2 + l2^2 + lc3^2)
          + 2 a c2 + 2 b c23 + 2 d c3
    M12 = I2 + I3 + m2 lc2^2 + m3 (l2^2 + lc3^2) + a c2 + b c23 + 2 d c3
    M13 = I3 + m3 lc3^2 + b c23 + d c3
    M22 = I2 + I3 + m2 lc2^2 + m3 (l2^2 + lc3^2) + 2 d c3
    M23 = I3 + m3 lc3^2 + d c3
    M33 = I3 + m3 lc3^2

M depends on q2 and q3 only. Its partial derivatives (s2 = sin q2, s3 = sin q3,
s23 = sin(q2 + q3), h2 = a s2 + b s23, h3 = b s23 + d s3):

    dM/dq2 = -[[2 h2, h2, b s23], [h2, 0, 0], [b s23, 0, 0]]
    dM/dq3 = -[[2 h3, h3 + d s3, h3], [h3 + d s3, 2 d s3, d s3], [h3, d s3, 0]]

and the Christoffel symbols of the first kind,
c_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i), C_ij = sum_k c_ijk dq_k, give

    C11 = -h2 dq2 - h3 dq3            C12 = -h2 (dq1 + dq2) - h3 dq3
    C13 = -h3 (dq1 + dq2 + dq3)
    C21 =  h2 dq1 - d s3 dq3          C22 = -d s3 dq3
    C23 = -d s3 (dq1 + dq2 + dq3)
    C31 =  h3 dq1 + d s3 dq2          C32 =  d s3 (dq1 + dq2)          C33 = 0

(Mdot - 2C is then skew-symmetric). The potential energy
U = g (m1 y_c1 + m2 y_c2 + m3 y_c3) gives G = dU/dq, with c1 = cos phi_1, c12 = cos phi_2,
c123 = cos phi_3:

    G3 = g m3 lc3 c123
    G2 = g (m2 lc2 + m3 l2) c12 + G3
    G1 = g (m1 lc1 + (m2 + m3) l1) c1 + G2
"""
from __future__ import annotations

import math

import numpy as np

#: the arm: lengths l (m), centres of mass lc (m), masses m (kg), inertias I (kg m^2)
#: about the centres of mass, gravity g (m/s^2) along -y
DEFAULT_PARAMS = {"l1": 0.5, "l2": 0.4, "l3": 0.3, "lc1": 0.22, "lc2": 0.18, "lc3": 0.12,
                  "m1": 3.0, "m2": 2.0, "m3": 1.0, "I1": 0.07, "I2": 0.03, "I3": 0.01,
                  "g": 9.81}
#: joint 1 is continuous; joints 2 and 3 turn within +-LIMIT rad
LIMIT = 2.5
EFFORT = (60.0, 30.0, 10.0)


class ThreeLinkPlanar:
    """M(q), C(q, dq), G(q) of the 3-link planar arm (keyword overrides of DEFAULT_PARAMS)."""

    def __init__(self, **overrides: float):
        unknown = set(overrides) - set(DEFAULT_PARAMS)
        if unknown:
            raise TypeError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
        self.params = {**DEFAULT_PARAMS, **overrides}
        p = self.params
        self.a = (p["m2"] * p["lc2"] + p["m3"] * p["l2"]) * p["l1"]
        self.b = p["m3"] * p["lc3"] * p["l1"]
        self.d = p["m3"] * p["lc3"] * p["l2"]

    def M(self, q) -> np.ndarray:
        p, a, b, d = self.params, self.a, self.b, self.d
        _, q2, q3 = (float(x) for x in q)
        c2, c3, c23 = math.cos(q2), math.cos(q3), math.cos(q2 + q3)
        k3 = p["I3"] + p["m3"] * p["lc3"] ** 2
        k2 = p["I2"] + p["m2"] * p["lc2"] ** 2 + p["m3"] * p["l2"] ** 2 + k3
        k1 = p["I1"] + p["m1"] * p["lc1"] ** 2 + (p["m2"] + p["m3"]) * p["l1"] ** 2 + k2
        m11 = k1 + 2 * a * c2 + 2 * b * c23 + 2 * d * c3
        m12 = k2 + a * c2 + b * c23 + 2 * d * c3
        m13 = k3 + b * c23 + d * c3
        m22 = k2 + 2 * d * c3
        m23 = k3 + d * c3
        return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, k3]])

    def C(self, q, dq) -> np.ndarray:
        a, b, d = self.a, self.b, self.d
        _, q2, q3 = (float(x) for x in q)
        d1, d2, d3 = (float(x) for x in dq)
        s3, s23 = math.sin(q3), math.sin(q2 + q3)
        h2 = a * math.sin(q2) + b * s23
        h3 = b * s23 + d * s3
        return np.array([
            [-h2 * d2 - h3 * d3, -h2 * (d1 + d2) - h3 * d3, -h3 * (d1 + d2 + d3)],
            [h2 * d1 - d * s3 * d3, -d * s3 * d3, -d * s3 * (d1 + d2 + d3)],
            [h3 * d1 + d * s3 * d2, d * s3 * (d1 + d2), 0.0]])

    def G(self, q) -> np.ndarray:
        p = self.params
        q1, q2, q3 = (float(x) for x in q)
        g3 = p["g"] * p["m3"] * p["lc3"] * math.cos(q1 + q2 + q3)
        g2 = p["g"] * (p["m2"] * p["lc2"] + p["m3"] * p["l2"]) * math.cos(q1 + q2) + g3
        g1 = p["g"] * (p["m1"] * p["lc1"] + (p["m2"] + p["m3"]) * p["l1"]) * math.cos(q1) + g2
        return np.array([g1, g2, g3])


def urdf(params: dict | None = None) -> str:
    """The URDF of the arm: inertials only (no <visual>: mmctl view draws its skeleton)."""
    p = {**DEFAULT_PARAMS, **(params or {})}

    def link(k: int) -> str:
        m, lc, inertia = p[f"m{k}"], p[f"lc{k}"], p[f"I{k}"]
        return (f'  <link name="link{k}">\n'
                f'    <inertial>\n'
                f'      <origin xyz="{lc:g} 0 0" rpy="0 0 0"/>\n'
                f'      <mass value="{m:g}"/>\n'
                f'      <inertia ixx="{1e-3 * inertia:g}" ixy="0" ixz="0" iyy="{inertia:g}" '
                f'iyz="0" izz="{inertia:g}"/>\n'
                f'    </inertial>\n'
                f'  </link>\n')

    def joint(k: int, parent: str, x: float) -> str:
        kind = "continuous" if k == 1 else "revolute"
        limit = (f'    <limit effort="{EFFORT[k - 1]:g}" velocity="5"/>\n' if k == 1 else
                 f'    <limit lower="{-LIMIT:g}" upper="{LIMIT:g}" effort="{EFFORT[k - 1]:g}" '
                 f'velocity="5"/>\n')
        return (f'  <joint name="joint{k}" type="{kind}">\n'
                f'    <parent link="{parent}"/>\n'
                f'    <child link="link{k}"/>\n'
                f'    <origin xyz="{x:g} 0 0" rpy="0 0 0"/>\n'
                f'    <axis xyz="0 0 1"/>\n' + limit +
                f'  </joint>\n')

    return ('<?xml version="1.0"?>\n'
            '<!-- generated by examples/closed_form_3link.py; do not edit -->\n'
            '<robot name="three_link">\n'
            f'  <mmctl gravity="0 {-p["g"]:g} 0"/>\n'
            '  <link name="base_link"/>\n'
            + "".join(link(k) for k in (1, 2, 3))
            + '  <link name="tool"/>\n'
            + joint(1, "base_link", 0.0) + joint(2, "link1", p["l1"])
            + joint(3, "link2", p["l2"])
            + '  <joint name="tool_joint" type="fixed">\n'
              '    <parent link="link3"/>\n'
              '    <child link="tool"/>\n'
              f'    <origin xyz="{p["l3"]:g} 0 0" rpy="0 0 0"/>\n'
              '  </joint>\n'
              '</robot>\n')


if __name__ == "__main__":
    print(urdf(), end="")
