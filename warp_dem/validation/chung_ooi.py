"""Chung & Ooi (2011) single-contact benchmarks, as reusable cases.

Each ``case*`` function builds a scene (gravity 0, float64 by default), runs one contact and returns a
small dataclass of measured quantities next to their analytical references, so the test suite and a
``warp-dem validate`` command can share them. This module holds the materials, the analytical
references, the one-contact runner ``run_contact`` and tests 1-4 and 7; tests 5, 6 and 8 build on it in
``chung_ooi_spin``, and ``chung_ooi_suite`` turns both into validation rows. References:
physics-reference §1.2 (the tests), §1.3 (analytical Hertz table), §1.4 (rigid-body sliding limits),
§2 (Hertz formulas).

Measurement conventions:

* overlap delta: R_i + R_j - |x_j - x_i| (pair) or R - (x - p).n (plane), sampled at the end of every
  step; the contact force is ``sim.state.forces`` of the same step (the force at those positions),
  projected on the contact normal.
* start and end of contact: linear interpolation of delta between the last sample outside contact
  and the first inside it (and the reverse at the end). Outside contact the spheres fly freely, so a
  leapfrog drift is linear there and the interpolation is exact to round-off.
* F_max and delta_max: vertex of the parabola through the largest sample and its two neighbours
  (``*_sampled`` keep the raw largest sample).
* restitution: ratio of the normal relative velocities after and before the contact.
* time steps are fractions of the elastic Hertz contact time t_c at the impact's normal speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# t_c = 2.86827 (m*^2/(R* E*^2 v))^(1/5) (physics-reference §2), the constant of the automatic time step:
# the contact law these cases measure does not use it, and ``table_check`` (tests/test_chung_ooi.py) pins
# the reference built from it against the printed §1.3 table
from ..timestep import HERTZ_CONSTANT


# --- materials (physics-reference §1.2) --------------------------------------------------------------

@dataclass(frozen=True)
class Solid:
    """Elastic constants of a benchmark material: E [Pa], nu [-], rho [kg/m^3]."""

    youngs_modulus: float
    poisson_ratio: float
    density: float

    def material(self, restitution: float = 1.0, friction: float = 0.0):
        import warp_dem as wd

        return wd.Material(self.density, self.youngs_modulus, self.poisson_ratio, restitution, friction)


SOLIDS = {
    "glass": Solid(48e9, 0.20, 2800.0),  # test 1
    "limestone": Solid(20e9, 0.25, 2500.0),  # test 1
    "al_alloy": Solid(70e9, 0.30, 2699.0),  # test 2
    "mg_alloy": Solid(40e9, 0.35, 1800.0),  # test 2
    "al_oxide": Solid(380e9, 0.23, 4000.0),  # tests 3, 4
    "cast_iron": Solid(100e9, 0.25, 7000.0),  # test 3
    "al_alloy_033": Solid(70e9, 0.33, 2700.0),  # tests 4, 6, 7 ("Al alloy (0.33)")
    "copper": Solid(120e9, 0.35, 8900.0),  # test 7
    "steel": Solid(208e9, 0.30, 7850.0),  # test 5
    "polyethylene": Solid(1e9, 0.40, 1400.0),  # test 5
    "nylon": Solid(2.5e9, 0.40, 1000.0),  # tests 6, 8
}


# --- analytical Hertz impact (physics-reference §2) --------------------------------------------------

@dataclass(frozen=True)
class HertzReference:
    """Elastic Hertz impact at normal approach speed ``speed``: delta_max [m], F_max [N], t_c [s]."""

    m_eff: float
    r_eff: float
    youngs_eff: float
    speed: float
    delta_max: float
    f_max: float
    contact_time: float
    stiffness: float  # k = 4/3 E* sqrt(R*): F = k delta^(3/2)


def hertz_reference(m_eff: float, r_eff: float, youngs_eff: float, speed: float) -> HertzReference:
    """delta_max = (15 m* v^2/(16 E* sqrt(R*)))^(2/5), F_max = k delta_max^(3/2),
    t_c = 2.86827 (m*^2/(R* E*^2 v))^(1/5)."""
    k = 4.0 / 3.0 * youngs_eff * math.sqrt(r_eff)
    d = (15.0 * m_eff * speed**2 / (16.0 * youngs_eff * math.sqrt(r_eff))) ** 0.4
    tc = HERTZ_CONSTANT * (m_eff**2 / (r_eff * youngs_eff**2 * speed)) ** 0.2
    return HertzReference(m_eff, r_eff, youngs_eff, speed, d, k * d**1.5, tc, k)


def sphere_mass(solid: Solid, radius: float) -> float:
    return 4.0 / 3.0 * math.pi * radius**3 * solid.density


def pair_reference(solid: Solid, radius: float, relative_speed: float) -> HertzReference:
    """Two identical spheres: m* = m/2, R* = R/2, E* = E/(2(1 - nu^2))."""
    e_star = solid.youngs_modulus / (2.0 * (1.0 - solid.poisson_ratio**2))
    return hertz_reference(sphere_mass(solid, radius) / 2.0, radius / 2.0, e_star, relative_speed)


def wall_reference(solid: Solid, radius: float, speed: float) -> HertzReference:
    """Sphere on a perfectly rigid plane: m* = m, R* = R, E* = E/(1 - nu^2)."""
    e_star = solid.youngs_modulus / (1.0 - solid.poisson_ratio**2)
    return hertz_reference(sphere_mass(solid, radius), radius, e_star, speed)


def rayleigh_time(solid: Solid, radius: float) -> float:
    """t_R = pi R sqrt(rho/G)/(0.1631 nu + 0.8766) (physics-reference §6)."""
    g = solid.youngs_modulus / (2.0 * (1.0 + solid.poisson_ratio))
    return math.pi * radius * math.sqrt(solid.density / g) / (0.1631 * solid.poisson_ratio + 0.8766)


#: physics-reference §1.3 rows used here: (solid, R [m], v [m/s], wall?) -> (m [kg], E* [Pa],
#: delta_max [um], F_max [N], t_c [us], t_R [us]) as printed in the table
TABLE_1_3 = {
    "T1 glass": (("glass", 0.010, 20.0, False), (1.1729e-2, 2.500e10, 274.11, 1.0697e4, 40.34, 12.93)),
    "T1 limestone": (("limestone", 0.010, 20.0, False), (1.0472e-2, 1.067e10, 368.30, 7.108e3, 54.20, 19.14)),
    "T2 Al alloy": (("al_alloy", 0.100, 0.2, True), (11.306, 7.692e10, 49.72, 1.1370e4, 731.7, 107.5)),
    "T2 Mg alloy": (("mg_alloy", 0.100, 0.2, True), (7.540, 4.558e10, 52.12, 7.233e3, 767.1, 117.3)),
    "T3 Al oxide": (("al_oxide", 0.0025, 3.9, True), (2.618e-4, 4.012e11, 8.089, 615.4, 6.105, 1.383)),
    "T3 cast iron": (("cast_iron", 0.0025, 3.9, True), (4.582e-4, 1.067e11, 17.19, 506.8, 12.97, 3.581)),
    "T7 Al alloy": (("al_alloy_033", 0.100, 0.4, False), (11.31, 3.928e10, 98.62, 1.147e4, 725.6, 108.2)),
    "T7 copper": (("copper", 0.100, 0.4, False), (37.28, 6.838e10, 127.3, 2.928e4, 936.8, 150.6)),
}


def table_check() -> dict:
    """Recompute the §1.3 rows from the formulas. Returns {row: {quantity: (formula, table)}}, in the
    table's units (kg, Pa, um, N, us, us)."""
    out = {}
    for row, ((name, r, v, wall), printed) in TABLE_1_3.items():
        s = SOLIDS[name]
        ref = wall_reference(s, r, v) if wall else pair_reference(s, r, v)
        mass = sphere_mass(s, r)
        values = (mass, ref.youngs_eff, ref.delta_max * 1e6, ref.f_max, ref.contact_time * 1e6,
                  rayleigh_time(s, r) * 1e6)
        keys = ("m", "E*", "delta_max", "F_max", "t_c", "t_R")
        out[row] = {k: (float(a), float(b)) for k, a, b in zip(keys, values, printed)}
    return out


# --- running one contact ------------------------------------------------------------------------------

@dataclass
class ContactHistory:
    """Samples at the end of each step: time [s], overlap [m], normal contact force [N]."""

    time: np.ndarray
    overlap: np.ndarray
    force: np.ndarray


def _sample(sim, geometry):
    x = sim.get("positions").astype(np.float64)
    f = sim.get("forces").astype(np.float64)
    return geometry(x, f)


def run_contact(sim, geometry, max_steps: int) -> ContactHistory:
    """Step one at a time from t = 0 until one contact has begun and ended; ``geometry(x, f)``
    returns (overlap, normal force)."""
    ts, ds, fs = [sim.time], [], []
    d, fn = _sample(sim, geometry)
    ds.append(d)
    fs.append(fn)
    started = False
    for _ in range(max_steps):
        sim.step(1)
        d, fn = _sample(sim, geometry)
        ts.append(sim.time)
        ds.append(d)
        fs.append(fn)
        if d > 0.0:
            started = True
        elif started:
            return ContactHistory(np.array(ts), np.array(ds), np.array(fs))
    raise RuntimeError(f"contact did not {'end' if started else 'begin'} within {max_steps} steps")


def _vertex(y: np.ndarray, i: int) -> float:
    """Peak of the parabola through y[i-1], y[i], y[i+1] (equal spacing)."""
    if i == 0 or i == len(y) - 1:
        return float(y[i])
    a, b, c = y[i - 1], y[i], y[i + 1]
    curv = a - 2.0 * b + c
    return float(b) if curv >= 0.0 else float(b - (a - c) ** 2 / (8.0 * curv))


def _contact_interval(h: ContactHistory) -> tuple[float, float]:
    inside = np.flatnonzero(h.overlap > 0.0)
    i0, i1 = inside[0], inside[-1]  # first and last sample in contact
    d, t = h.overlap, h.time
    t_start = t[i0 - 1] + (t[i0] - t[i0 - 1]) * (-d[i0 - 1]) / (d[i0] - d[i0 - 1])
    t_end = t[i1] + (t[i1 + 1] - t[i1]) * d[i1] / (d[i1] - d[i1 + 1])
    return float(t_start), float(t_end)


# --- normal impacts: tests 1, 2, 3 --------------------------------------------------------------------

@dataclass
class NormalImpact:
    """One normal impact: measured values and the elastic Hertz reference at the same speed."""

    case: str
    reference: HertzReference
    dt: float
    dt_fraction: float  # dt / t_c (elastic Hertz t_c)
    restitution_target: float
    restitution: float  # measured e = -v_n'/v_n
    delta_max: float
    delta_max_sampled: float
    f_max: float
    f_max_sampled: float
    contact_time: float
    hertz_law_residual: float  # max |F - k delta^(3/2)| / max F over the contact samples
    steps_in_contact: int
    history: ContactHistory = field(repr=False)

    def rel(self, name: str) -> float:
        """Relative error of delta_max, f_max or contact_time against the Hertz reference."""
        ref = {"delta_max": self.reference.delta_max, "delta_max_sampled": self.reference.delta_max,
               "f_max": self.reference.f_max, "f_max_sampled": self.reference.f_max,
               "contact_time": self.reference.contact_time}[name]
        return getattr(self, name) / ref - 1.0


def normal_impact(solid: Solid | str, radius: float, speed: float, *, wall: bool, restitution: float = 1.0,
                  friction: float = 0.0, dt_fraction: float = 0.01, dt: float | None = None,
                  gap_steps: float = 0.3, precision: str = "float64", device: str | None = None,
                  case: str = "") -> NormalImpact:
    """Head-on impact of two identical spheres at +-``speed`` (relative 2 x speed) or, with ``wall``,
    of one sphere at ``speed`` on a perfectly rigid plane. dt = ``dt_fraction`` x elastic t_c (or ``dt``
    [s] if given); the spheres start ``gap_steps`` x (relative speed x dt) apart, so the contact begins
    in the first step, at that phase of the step."""
    import warp_dem as wd

    s = SOLIDS[solid] if isinstance(solid, str) else solid
    mat = s.material(restitution, friction)
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    if wall:
        ref = wall_reference(s, radius, speed)
        dt = dt_fraction * ref.contact_time if dt is None else float(dt)
        gap = gap_steps * speed * dt
        scene.add_spheres([[0.0, 0.0, radius + gap]], radius, mat, velocities=[[0.0, 0.0, -speed]])
        scene.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), None)

        def geometry(x, f):
            return radius - x[0, 2], f[0, 2]
    else:
        ref = pair_reference(s, radius, 2.0 * speed)
        dt = dt_fraction * ref.contact_time if dt is None else float(dt)
        gap = gap_steps * 2.0 * speed * dt
        c = radius + 0.5 * gap
        scene.add_spheres([[-c, 0.0, 0.0], [c, 0.0, 0.0]], radius, mat,
                          velocities=[[speed, 0.0, 0.0], [-speed, 0.0, 0.0]])

        def geometry(x, f):
            d = x[1] - x[0]
            dist = np.linalg.norm(d)
            return 2.0 * radius - dist, -np.dot(f[0], d) / dist
    sim = wd.Simulation(scene, dt=dt, precision=precision, device=device)
    dt_fraction = dt / ref.contact_time
    h = run_contact(sim, geometry, max_steps=int(10.0 / dt_fraction) + 10)
    v = sim.get("velocities").astype(np.float64)
    e = v[0, 2] / speed if wall else (v[1, 0] - v[0, 0]) / (2.0 * speed)
    inside = h.overlap > 0.0
    t0, t1 = _contact_interval(h)
    i_d, i_f = int(np.argmax(h.overlap)), int(np.argmax(h.force))
    law = ref.stiffness * np.clip(h.overlap, 0.0, None) ** 1.5
    return NormalImpact(
        case=case, reference=ref, dt=dt, dt_fraction=dt_fraction, restitution_target=restitution,
        restitution=float(e), delta_max=_vertex(h.overlap, i_d), delta_max_sampled=float(h.overlap[i_d]),
        f_max=_vertex(h.force, i_f), f_max_sampled=float(h.force[i_f]), contact_time=t1 - t0,
        hertz_law_residual=float(np.abs(h.force[inside] - law[inside]).max() / h.force.max()),
        steps_in_contact=int(inside.sum()), history=h)


def case1(material: str = "glass", dt_fraction: float = 0.01, **kw) -> NormalImpact:
    """Test 1: elastic impact of two identical spheres, R = 10 mm, +-10 m/s, e = 1 (mu 0.35, unused)."""
    return normal_impact(material, 0.010, 10.0, wall=False, restitution=1.0, friction=0.35,
                         dt_fraction=dt_fraction, case=f"T1 {material}", **kw)


def case2(material: str = "al_alloy", dt_fraction: float = 0.01, **kw) -> NormalImpact:
    """Test 2: elastic impact of a sphere on a rigid plane, R = 100 mm, 0.2 m/s, e = 1, mu = 0."""
    return normal_impact(material, 0.100, 0.2, wall=True, restitution=1.0, friction=0.0,
                         dt_fraction=dt_fraction, case=f"T2 {material}", **kw)


def case3(material: str = "al_oxide", restitution: float = 0.5, speed: float = 3.9, dt_fraction: float = 0.005,
          **kw) -> NormalImpact:
    """Test 3: damped normal impact on a rigid plane, R = 2.5 mm, 3.9 m/s, mu = 0; e_out vs e_in."""
    return normal_impact(material, 0.0025, speed, wall=True, restitution=restitution, friction=0.0,
                         dt_fraction=dt_fraction, case=f"T3 {material} e={restitution} v={speed}", **kw)


def speed_study_dt(material: str = "al_oxide", fraction: float = 0.005, fastest: float = 10.0) -> float:
    """One fixed dt for the speed study of test 3: ``fraction`` x t_c of the fastest impact."""
    return fraction * wall_reference(SOLIDS[material], 0.0025, fastest).contact_time


#: contact starts spread over a step (gap_steps): the dashpot error depends strongly on this phase
PHASES = tuple((k + 0.5) / 12 for k in range(12))


def restitution_study(materials=("al_oxide", "cast_iron"), restitutions=(0.2, 0.4, 0.5, 0.6, 0.8),
                      dt_fractions=(1 / 50, 1 / 100, 1 / 200), speed: float = 3.9, phases=PHASES) -> list[dict]:
    """e_out - e_in of test 3 for each material, e_in and dt/t_c, over contact-start ``phases`` within
    a step (the half-step dashpot is first order in dt). Each row: the signed errors per phase, their
    mean and the largest |error|."""
    rows = []
    for m in materials:
        for e in restitutions:
            for f in dt_fractions:
                err = np.array([case3(m, e, speed, f, gap_steps=p).restitution - e for p in phases])
                rows.append(dict(material=m, e_in=e, dt_fraction=f, errors=err, mean_error=float(err.mean()),
                                 max_error=float(np.abs(err).max())))
    return rows


# --- test 4: oblique impact on a rigid plane ------------------------------------------------------------

@dataclass
class ObliqueImpact:
    """Test 4 at incidence ``theta`` [deg] from the normal. Measured: e_n = -v_z'/v_z, e_t = v_t'/v_t
    (centre of mass), omega = post-impact spin about the axis n x t (rad/s, positive in the sense
    friction drives it), rebound tangent tan(phi') = v_ct'/v_n' at the contact point. ``rigid_*``: the
    gross-sliding rigid-body values of physics-reference §1.4 (meaningful where ``sliding``)."""

    theta: float
    dt: float
    e_n: float
    e_t: float
    omega: float
    rebound_tan: float
    rigid_e_t: float
    rigid_omega: float
    rigid_rebound_tan: float
    sliding: bool  # tan(theta) >= 3.5 mu (1 + e): friction saturated through the contact

    @property
    def rebound_angle(self) -> float:
        return math.degrees(math.atan(self.rebound_tan))

    @property
    def rigid_rebound_angle(self) -> float:
        return math.degrees(math.atan(self.rigid_rebound_tan))


def case4(theta: float, dt_fraction: float = 0.01, speed: float = 3.9, restitution: float = 0.98,
          friction: float = 0.092, material: str = "al_oxide", radius: float = 0.0025,
          gap_steps: float = 0.3, precision: str = "float64", device: str | None = None) -> ObliqueImpact:
    """Sphere hits the rigid plane z = 0 with |v| = ``speed`` at ``theta`` degrees from the normal,
    moving along +x, no initial spin. dt = ``dt_fraction`` x elastic t_c at the normal speed."""
    import warp_dem as wd

    s = SOLIDS[material]
    th = math.radians(theta)
    vt, vn = speed * math.sin(th), speed * math.cos(th)
    ref = wall_reference(s, radius, vn)
    dt = dt_fraction * ref.contact_time
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.0, 0.0, radius + gap_steps * vn * dt]], radius, s.material(restitution, friction),
                      velocities=[[vt, 0.0, -vn]])
    scene.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), None)
    sim = wd.Simulation(scene, dt=dt, precision=precision, device=device)
    run_contact(sim, lambda x, f: (radius - x[0, 2], f[0, 2]), max_steps=int(10.0 / dt_fraction) + 10)
    v = sim.get("velocities").astype(np.float64)[0]
    w = sim.get("angular_velocities").astype(np.float64)[0]
    # contact normal n = -z (sphere to wall): v_c = v + R w x n, so v_cx = v_x - R w_y
    vcx = v[0] - radius * w[1]
    mu1e = friction * (1.0 + restitution)
    return ObliqueImpact(
        theta=theta, dt=dt, e_n=v[2] / vn, e_t=v[0] / vt, omega=w[1], rebound_tan=vcx / v[2],
        rigid_e_t=1.0 - mu1e / math.tan(th), rigid_omega=2.5 * mu1e * vn / radius,
        rigid_rebound_tan=(math.tan(th) - 3.5 * mu1e) / restitution, sliding=math.tan(th) >= 3.5 * mu1e)


# --- test 7: two spheres with opposite spins ------------------------------------------------------------

@dataclass
class CounterSpin:
    """Test 7 at spin ``omega0``: after the contact the tangential centre-of-mass velocities (m/s) and
    the change of spin must vanish, since the contact points move together."""

    omega0: float
    dt: float
    e_n: float
    tangential_velocity: float  # largest component of either sphere's velocity across the approach [m/s]
    spin_error: float  # max |w' - w0| / w0 over both spheres and all components
    tangential_force: float  # max |F_t| seen during the contact [N]


def case7(omega0: float, dt_fraction: float = 0.01, speed: float = 0.2, restitution: float = 0.5,
          friction: float = 0.4, material: str = "al_alloy_033", radius: float = 0.100,
          direction=(1.0, 0.0, 0.0), spin_axis=(0.0, 0.0, 1.0), gap_steps: float = 0.3,
          precision: str = "float64", device: str | None = None) -> CounterSpin:
    """Two identical spheres approach along ``direction`` at +-``speed``, spinning +omega0 and -omega0
    about ``spin_axis`` (made perpendicular to ``direction``)."""
    import warp_dem as wd

    s = SOLIDS[material]
    ref = pair_reference(s, radius, 2.0 * speed)
    dt = dt_fraction * ref.contact_time
    n = np.asarray(direction, dtype=np.float64)
    n = n / np.linalg.norm(n)
    a = np.asarray(spin_axis, dtype=np.float64)
    a = a - np.dot(a, n) * n
    a = a / np.linalg.norm(a)
    c = radius + 0.5 * gap_steps * 2.0 * speed * dt
    w0 = np.array([omega0 * a, -omega0 * a])
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([-c * n, c * n], radius, s.material(restitution, friction),
                      velocities=[speed * n, -speed * n], angular_velocities=w0)
    sim = wd.Simulation(scene, dt=dt, precision=precision, device=device)
    ft = []

    def tangential(u):
        return u - np.outer(u @ n, n)

    def geometry(x, f):
        ft.append(float(np.abs(tangential(f)).max()))
        return 2.0 * radius - np.linalg.norm(x[1] - x[0]), -np.dot(f[0], n)

    run_contact(sim, geometry, max_steps=int(10.0 / dt_fraction) + 10)
    v = sim.get("velocities").astype(np.float64)
    w = sim.get("angular_velocities").astype(np.float64)
    return CounterSpin(omega0=omega0, dt=dt, e_n=float(np.dot(v[1] - v[0], n) / (2.0 * speed)),
                       tangential_velocity=float(np.abs(tangential(v)).max()),
                       spin_error=float(np.abs(w - w0).max() / omega0), tangential_force=max(ft))

