"""The contact network of a live simulation: every touching pair and sphere-wall contact with its force,
split into elastic and dissipative parts, evaluated by the same pure contact law the step applies.

Nothing here runs during a step: ``contact_network(sim)`` launches two small kernels of its own over
the simulation's arrays as they are between steps (pairs, and wall contact records), reading the stored
tangential springs and never writing them, and calling ``physics.hertz_mindlin.make_contact_law``: the
``@wp.func`` the pair pass and the wall stage call.

What the last force pass applied, and how it is reproduced
----------------------------------------------------------
When ``Simulation.step`` returns, the positions are x(t), the forces those of the last pass at x(t),
and each contact's spring the one that pass wrote. That pass saw, in its dashpots, the half-step
velocity v(t - dt/2) (velocity Verlet; the closing half kick then made v(t) = v(t - dt/2) +
dt/2 (F/m + g)), the predicted velocity (``verlet_predicted``, stored) or v(t) itself (``euler``, or
no step taken yet). The network is the law evaluated at x(t) with the stored spring as it stands and
an increment of zero (``dt = 0``: the spring is only projected onto the tangent plane it already lies
in), and with the dashpot velocity the pass saw (reconstructed as v(t) - dt/2 (F/m + g) for Verlet,
exact to one rounding of v). Where the pass stuck, the law gives back its force, -k_t xi - c_t v_t;
where it slid, the pass stored the spring that carries the Coulomb force alone (xi = -F_t/k_t), so
the force is -k_t xi (flagged ``sliding``: |k_t xi| = mu_k F_n to the ``slide_tolerance``). Hence the
sum of the network's forces on each sphere equals ``sim.get("forces")`` to round-off (tested), unless
particles were inserted or removed at the last check (their partners' forces still hold them), or
``sim.set("positions", ...)`` recomputed the forces with the current velocities (then pass
``dashpots="current"``).

The split
---------
normal: F_n = max(k_n delta^(3/2) + c_n d(delta)/dt, 0) (repulsive, >= 0); ``normal_elastic`` =
k_n delta^(3/2) (the law at rest, the same delta), ``normal_dissipative`` = F_n - elastic (the dashpot;
-elastic where the force is clipped to zero). tangential (on the first body): ``tangential_elastic``
= -k_t xi (the spring), ``tangential_dissipative`` = F_t - elastic (the dashpot, -c_t v_t; zero
while sliding, where the spring carries the whole capped force and the work is dissipated by sliding).
Rolling-resistance couples are not included (``torque_first`` / ``torque_second`` are the tangential
force's torques, a n x F_t, lever arms a = R - delta/2 between spheres, R on a wall).
"""

import dataclasses
import functools

import numpy as np
import warp as wp

from .. import diagnostics as dg
from ..physics.constants import contact_geometry_struct, pair_constants_struct
from ..physics.hertz_mindlin import make_contact_law
from ..physics.wall_law import make_wall_geometry
from ..precision import types

#: relative tolerance of |k_t xi| = mu_k F_n that marks a contact the last pass slid (per precision)
SLIDE_TOLERANCE = {"float32": 1e-4, "float64": 1e-8}
#: the friction coefficient that disables the Coulomb cap in the elastic evaluation
_NO_CAP = 1.0e30


@functools.cache
def make_pair_network_kernel(scalar, friction: bool, damping: str, tangential: str):
    """The law over listed pairs at the current state (module docstring): touching flag, normal,
    overlap, the normal force and its elastic part, the tangential force and its elastic part, sliding,
    the torques, and the same contact evaluated from the partner's side (Newton's third law)."""
    vec3 = types(scalar).vec3
    law = make_contact_law(scalar, friction, damping, tangential)
    geometry = contact_geometry_struct(scalar)
    constants = pair_constants_struct(scalar)

    @wp.func
    def uncapped(c: constants):
        e = constants()
        e.youngs = c.youngs
        e.shear = c.shear
        e.damping = c.damping
        e.static_friction = scalar(_NO_CAP)
        e.friction = scalar(_NO_CAP)
        e.rolling_friction = c.rolling_friction
        return e

    @wp.func
    def evaluate(n: vec3, overlap: scalar, v_c: vec3, xi: vec3, r_eff: scalar, m_eff: scalar, c: constants,
                 v_ref: scalar, slide_tolerance: scalar):
        """(F_n, F_n elastic, F_t, F_t elastic, sliding) of one contact seen from its first body."""
        zero = scalar(0.0)
        vzero = vec3(zero, zero, zero)
        g = geometry()
        g.normal = n
        g.overlap = overlap
        g.v_contact = v_c
        g.v_damp = v_c
        g.r_eff = r_eff
        g.m_eff = m_eff
        g.twist = zero
        f_n, f_t, xi_a = law(g, c, xi, v_ref, zero)  # dt = 0: the spring as stored, no increment
        g.v_contact = vzero
        g.v_damp = vzero
        f_n_el, f_t_el, xi_b = law(g, uncapped(c), xi, v_ref, zero)  # at rest, no Coulomb cap: -k_t xi
        slide = int(0)
        if wp.static(friction):
            limit = c.friction * f_n
            if limit <= zero:
                slide = 1
            elif wp.abs(wp.length(f_t_el) - limit) <= slide_tolerance * limit:
                slide = 1  # the pass slid and stored xi = -F_t/k_t: the force is the spring's
                f_t = f_t_el
        return f_n, f_n_el, f_t, f_t_el, slide

    @wp.kernel(module="unique")
    def pair_network(
        # Model:
        particle_radius: wp.array(dtype=scalar),  # (N,) m
        particle_mass: wp.array(dtype=scalar),  # (N,) kg
        particle_material: wp.array(dtype=wp.int32),  # (N,)
        pair_constants: wp.array(dtype=constants),  # (M*M,)
        num_materials: int,
        damping_reference_speed: scalar,  # m/s
        slide_tolerance: scalar,  # relative
        # State in:
        positions: wp.array(dtype=vec3),  # (N,) m
        dashpot_velocities: wp.array(dtype=vec3),  # (N,) m/s, as the last pass's dashpots saw them
        dashpot_angular_velocities: wp.array(dtype=vec3),  # (N,) rad/s
        # Contacts in (read, never written):
        pair_first: wp.array(dtype=wp.int32),  # (P,) slot of the pair's first sphere (the lower id)
        pair_second: wp.array(dtype=wp.int32),  # (P,) slot of the other
        pair_slot: wp.array(dtype=wp.int32),  # (P,) flat index i*K + k of its spring (owner i: the lower slot)
        spring_sign: wp.array(dtype=scalar),  # (P,) 1 if the first sphere owns the spring, -1 if its partner does
        contact_history: wp.array(dtype=vec3),  # (N*K,) m
        # Out:
        touching: wp.array(dtype=wp.int32),  # (P,) 1 if the pair touches
        normal_out: wp.array(dtype=vec3),  # (P,) unit, from the first sphere to the second
        overlap_out: wp.array(dtype=scalar),  # (P,) m
        normal_force: wp.array(dtype=scalar),  # (P,) N, F_n >= 0
        normal_elastic: wp.array(dtype=scalar),  # (P,) N
        tangential_force: wp.array(dtype=vec3),  # (P,) N on the first sphere
        tangential_elastic: wp.array(dtype=vec3),  # (P,) N on the first sphere
        sliding: wp.array(dtype=wp.int32),  # (P,)
        torque_i: wp.array(dtype=vec3),  # (P,) N m on the first sphere
        torque_j: wp.array(dtype=vec3),  # (P,) N m on the second
        reverse_force: wp.array(dtype=vec3),  # (P,) N on the second sphere, the law evaluated from its side
    ):
        p = wp.tid()
        i = pair_first[p]
        j = pair_second[p]
        zero = scalar(0.0)
        x = positions[i]
        d = positions[j] - x
        ri = particle_radius[i]
        rj = particle_radius[j]
        reach = ri + rj
        dist_sq = wp.length_sq(d)
        if dist_sq >= reach * reach or dist_sq <= zero:  # as the pair pass decides it
            touching[p] = 0
            return
        touching[p] = 1
        dist = wp.sqrt(dist_sq)
        overlap = reach - dist
        n = d / dist
        mi = particle_mass[i]
        mj = particle_mass[j]
        c = pair_constants[particle_material[i] * num_materials + particle_material[j]]
        arm_i = ri - scalar(0.5) * overlap
        arm_j = rj - scalar(0.5) * overlap
        v_c = dashpot_velocities[i] - dashpot_velocities[j]
        if wp.static(friction):
            v_c = v_c + wp.cross(arm_i * dashpot_angular_velocities[i] + arm_j * dashpot_angular_velocities[j], n)
        xi = vec3(zero, zero, zero)
        if wp.static(friction):
            xi = spring_sign[p] * contact_history[pair_slot[p]]
        r_eff = ri * rj / (ri + rj)
        m_eff = mi * mj / (mi + mj)
        f_n, f_n_el, f_t, f_t_el, slide = evaluate(n, overlap, v_c, xi, r_eff, m_eff, c, damping_reference_speed,
                                                   slide_tolerance)
        normal_out[p] = n
        overlap_out[p] = overlap
        normal_force[p] = f_n
        normal_elastic[p] = f_n_el
        tangential_force[p] = f_t
        tangential_elastic[p] = f_t_el
        sliding[p] = slide
        tn = wp.cross(n, f_t)
        torque_i[p] = arm_i * tn
        torque_j[p] = arm_j * tn
        # the same contact from the second sphere's side: normal -n, contact velocity -v_c, spring -xi
        c_r = pair_constants[particle_material[j] * num_materials + particle_material[i]]
        g_n, g_n_el, g_t, g_t_el, g_slide = evaluate(-n, overlap, -v_c, -xi, r_eff, m_eff, c_r,
                                                     damping_reference_speed, slide_tolerance)
        reverse_force[p] = g_t + g_n * n

    return pair_network


@functools.cache
def make_wall_network_kernel(scalar, friction: bool, damping: str, tangential: str):
    """The law over the wall stage's contact records at the current state (module docstring)."""
    vec3 = types(scalar).vec3
    law = make_contact_law(scalar, friction, damping, tangential)
    wall_geometry = make_wall_geometry(scalar)
    constants = pair_constants_struct(scalar)
    K = dg.WALL_CONTACTS

    @wp.kernel(module="unique")
    def wall_network(
        # Model:
        particle_radius: wp.array(dtype=scalar),  # (N,) m
        particle_mass: wp.array(dtype=scalar),  # (N,) kg
        particle_material: wp.array(dtype=wp.int32),  # (N,)
        wall_constants: wp.array(dtype=constants),  # (M*W,)
        num_walls: int,
        damping_reference_speed: scalar,  # m/s
        slide_tolerance: scalar,  # relative
        # State in:
        positions: wp.array(dtype=vec3),  # (N,) m
        dashpot_velocities: wp.array(dtype=vec3),  # (N,) m/s
        dashpot_angular_velocities: wp.array(dtype=vec3),  # (N,) rad/s
        # Records in (read, never written):
        record_index: wp.array(dtype=wp.int32),  # (C,) flat record index i*K_W + r
        record_wall: wp.array(dtype=wp.int32),  # (N*K_W,) internal wall index
        record_key: wp.array(dtype=wp.int32),  # (N*K_W,) surface key
        record_normal: wp.array(dtype=vec3),  # (N*K_W,) unit, from the wall into the sphere
        record_overlap: wp.array(dtype=scalar),  # (N*K_W,) m
        wall_key: wp.array(dtype=wp.int32),  # (N*K_W,) 1 + surface key of each spring slot
        wall_history: wp.array(dtype=vec3),  # (N*K_W,) m
        wall_surface_velocity: wp.array(dtype=vec3),  # (C,) m/s, the wall's velocity at each contact point
        wall_spin: wp.array(dtype=vec3),  # (C,) rad/s, the wall's angular velocity
        # Out:
        normal_force: wp.array(dtype=scalar),  # (C,) N
        normal_elastic: wp.array(dtype=scalar),  # (C,) N
        tangential_force: wp.array(dtype=vec3),  # (C,) N on the sphere
        tangential_elastic: wp.array(dtype=vec3),  # (C,) N on the sphere
        sliding: wp.array(dtype=wp.int32),  # (C,)
        torque_sphere: wp.array(dtype=vec3),  # (C,) N m on the sphere
    ):
        q = wp.tid()
        rec = record_index[q]
        i = rec // K
        base = i * K
        zero = scalar(0.0)
        vzero = vec3(zero, zero, zero)
        x = positions[i]
        ri = particle_radius[i]
        nrm = record_normal[rec]
        overlap = record_overlap[rec]
        v_wall = wall_surface_velocity[q]
        v = dashpot_velocities[i] - v_wall
        w = dashpot_angular_velocities[i]
        point = x - (ri - overlap) * nrm
        g = wall_geometry(x, ri, particle_mass[i], v, w, v, w, point, nrm)
        g.overlap = overlap
        g.twist = zero
        c = wall_constants[particle_material[i] * num_walls + record_wall[rec]]
        xi = vzero
        if wp.static(friction):
            key = record_key[rec] + 1
            for s in range(K):
                if wall_key[base + s] == key:
                    xi = wall_history[base + s]
        f_n, f_t, xi_a = law(g, c, xi, damping_reference_speed, zero)
        g.v_contact = vzero
        g.v_damp = vzero
        e = constants()
        e.youngs = c.youngs
        e.shear = c.shear
        e.damping = c.damping
        e.static_friction = scalar(_NO_CAP)
        e.friction = scalar(_NO_CAP)
        e.rolling_friction = c.rolling_friction
        f_n_el, f_t_el, xi_b = law(g, e, xi, damping_reference_speed, zero)
        slide = int(0)
        if wp.static(friction):
            limit = c.friction * f_n
            if limit <= zero:
                slide = 1
            elif wp.abs(wp.length(f_t_el) - limit) <= slide_tolerance * limit:
                slide = 1
                f_t = f_t_el
        normal_force[q] = f_n
        normal_elastic[q] = f_n_el
        tangential_force[q] = f_t
        tangential_elastic[q] = f_t_el
        sliding[q] = slide
        torque_sphere[q] = ri * wp.cross(g.normal, f_t)

    return wall_network


@dataclasses.dataclass
class ContactTable:
    """One row per contact. ``first`` is a sphere id; ``second`` the partner: a sphere id (> first) in
    ``pairs``, a wall id in ``walls``. Vectors are (C, 3), in metres and newtons:

    - ``centre``: the first sphere's centre; ``point``: the contact point (mid-overlap between spheres;
      the closest point on a wall);
    - ``normal``: unit, from the first sphere towards the second body; ``overlap`` [m];
    - ``branch``: from the first sphere's centre to the second's (pairs), to the contact point (walls);
    - ``normal_elastic``, ``normal_dissipative`` (C,) [N], repulsive positive, their sum ``normal_force``
      = F_n >= 0; ``tangential_elastic``, ``tangential_dissipative`` (C, 3) [N] on the first sphere, their
      sum ``tangential_force``; ``force`` = F_t - F_n n, on the first sphere (the second gets -force);
    - ``sliding``: at the Coulomb limit in the last pass; ``torque_first``, ``torque_second`` [N m]: the
      tangential force's torques (rolling couples not included);
    - ``reverse_force`` (pairs only): the law evaluated from the second sphere's side, the force on it
      (Newton's third law: -force to round-off).
    """

    kind: str
    first: np.ndarray
    second: np.ndarray
    centre: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    branch: np.ndarray
    overlap: np.ndarray
    normal_elastic: np.ndarray
    normal_dissipative: np.ndarray
    tangential_elastic: np.ndarray
    tangential_dissipative: np.ndarray
    sliding: np.ndarray
    torque_first: np.ndarray
    torque_second: np.ndarray
    reverse_force: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.first)

    @property
    def normal_force(self) -> np.ndarray:
        return self.normal_elastic + self.normal_dissipative

    @property
    def tangential_force(self) -> np.ndarray:
        return self.tangential_elastic + self.tangential_dissipative

    @property
    def force(self) -> np.ndarray:
        return self.tangential_force - self.normal_force[:, None] * self.normal

    def to_dataframe(self):
        """A pandas DataFrame, one row per contact (vectors as _x, _y, _z columns; units in ``attrs``)."""
        import pandas as pd

        cols = {"kind": np.full(len(self), self.kind), "first": self.first, "second": self.second}
        for name in ("centre", "point", "normal", "branch"):
            for k, a in enumerate("xyz"):
                cols[f"{name}_{a}"] = getattr(self, name)[:, k]
        cols["overlap"] = self.overlap
        cols["normal_force"] = self.normal_force
        cols["normal_elastic"] = self.normal_elastic
        cols["normal_dissipative"] = self.normal_dissipative
        for name in ("force", "tangential_elastic", "tangential_dissipative"):
            v = getattr(self, name)
            for k, a in enumerate("xyz"):
                cols[f"{name}_{a}"] = v[:, k]
        cols["sliding"] = self.sliding
        df = pd.DataFrame(cols)
        df.attrs["units"] = dict(UNITS)
        return df


UNITS = {"centre": "m", "point": "m", "normal": "1", "branch": "m", "overlap": "m", "normal_force": "N",
         "normal_elastic": "N", "normal_dissipative": "N", "force": "N", "tangential_elastic": "N",
         "tangential_dissipative": "N", "torque": "N m"}


@dataclasses.dataclass
class ContactNetwork:
    """The contacts of a simulation at ``time`` [s]: ``pairs`` (sphere-sphere, ``ContactTable``) and
    ``walls`` (sphere-wall: planes and mesh surfaces); ``ids`` the active particles (increasing), the
    rows of ``particle_forces``."""

    time: float
    steps: int
    ids: np.ndarray
    pairs: ContactTable
    walls: ContactTable

    def particle_forces(self, walls: bool = True) -> np.ndarray:
        """(N, 3) [N]: the sum of the contact forces on each particle (rows for ``ids``), as
        ``sim.get("forces")`` holds them; ``walls=False`` leaves the wall contacts out."""
        return self._sum("force", walls)

    def particle_torques(self, walls: bool = True) -> np.ndarray:
        """(N, 3) [N m]: the sum of the tangential forces' torques on each particle (no rolling couples)."""
        return self._sum("torque", walls)

    def _sum(self, what: str, walls: bool) -> np.ndarray:
        out = np.zeros((len(self.ids), 3))
        row = np.searchsorted(self.ids, self.pairs.first), np.searchsorted(self.ids, self.pairs.second)
        if what == "force":
            f = self.pairs.force
            np.add.at(out, row[0], f)
            np.add.at(out, row[1], -f)
        else:
            np.add.at(out, row[0], self.pairs.torque_first)
            np.add.at(out, row[1], self.pairs.torque_second)
        if walls and len(self.walls):
            w = np.searchsorted(self.ids, self.walls.first)
            np.add.at(out, w, self.walls.force if what == "force" else self.walls.torque_first)
        return out

    def wall_forces(self, num_walls: int | None = None) -> np.ndarray:
        """(W, 3) [N]: the force the spheres exert on each wall id (as ``sim.wall_loads()[w]["force"]``)."""
        n = int(num_walls if num_walls is not None else (self.walls.second.max() + 1 if len(self.walls) else 0))
        out = np.zeros((n, 3))
        np.add.at(out, self.walls.second, -self.walls.force)
        return out

    def to_dataframe(self):
        """Both tables in one pandas DataFrame (column ``kind``: "pair" or "wall")."""
        import pandas as pd

        return pd.concat([self.pairs.to_dataframe(), self.walls.to_dataframe()], ignore_index=True)


def _dashpot_velocities(sim, dashpots: str):
    """The velocities the last force pass's dashpots saw (module docstring), as device arrays."""
    st, m = sim.state, sim.model
    if dashpots not in ("auto", "current", "half_step"):
        raise ValueError(f"contact_network: dashpots={dashpots!r}; allowed: 'auto', 'current', 'half_step'")
    if sim.integrator == "verlet_predicted" and dashpots == "auto":
        return st.velocities_predicted, st.angular_velocities_predicted
    if dashpots == "current" or (dashpots == "auto" and (sim.integrator == "euler" or sim.steps == 0)):
        return st.velocities, st.angular_velocities
    np_s = types(m.features.scalar).numpy
    h = np_s(0.5 * sim.dt)
    a = st.forces.numpy() * m.particle_inv_mass.numpy()[:, None] + sim.walls.gravity.numpy()[0]
    v = st.velocities.numpy() - h * a
    w = st.angular_velocities.numpy()
    if m.features.rotation:
        w = w - h * (st.torques.numpy() * m.particle_inv_inertia.numpy()[:, None])
    vec3 = m.features.vec3
    return (wp.array(v.astype(np_s), dtype=vec3, device=m.device),
            wp.array(w.astype(np_s), dtype=vec3, device=m.device))


def _empty(kind: str) -> ContactTable:
    z3, z1, zi = np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
    return ContactTable(kind, zi, zi, z3, z3, z3, z3, z1, z1, z1, z3, z3, np.zeros(0, bool), z3, z3,
                        z3 if kind == "pair" else None)


def contact_network(sim, walls: bool = True, dashpots: str = "auto") -> ContactNetwork:
    """The contact network of ``sim`` now (module docstring): ``pairs`` by id, lower id first, sorted;
    ``walls``: every sphere-wall contact record (planes and mesh surfaces; ``walls=False`` skips
    them). ``dashpots``: the velocities the last pass's dashpots saw: "auto" (see the module
    docstring), "current" (v(t), e.g. after ``sim.set("positions", ...)``) or "half_step"."""
    m, st, c = sim.model, sim.state, sim.contacts
    f = m.features
    unknown = [name for name, on in (("cohesion", bool(f.cohesion)), ("periodic axes", f.periodic),
                                     ("frozen spheres", f.frozen)) if on]
    if unknown:  # (the network evaluates the dry law between non-periodic, free spheres)
        raise ValueError(f"contact_network: the scene has {', '.join(unknown)}, which the contact network does not "
                         "evaluate yet; allowed: scenes without them")
    scalar, vec3 = f.scalar, f.vec3
    precision = types(scalar).name
    dev = m.device
    a = sim.num_active
    slot_ids = sim.slot_ids
    v_d, w_d = _dashpot_velocities(sim, dashpots)
    tol = scalar(SLIDE_TOLERANCE[precision])
    v_ref = scalar(sim.damping_reference_speed)
    ids = sim.ids()

    # pairs: every listed slot (the kernel decides touching as the pass does), seen from the lower id
    mask, owner, partner = c.listed()
    flat = np.flatnonzero(mask.ravel())
    keep = (owner < a) & (partner < a)
    owner, partner, flat = owner[keep], partner[keep], flat[keep]
    pairs = _empty("pair")
    if len(owner):
        P = len(owner)
        flip = slot_ids[owner] > slot_ids[partner]  # the partner has the lower id: it is the first sphere
        first, second = np.where(flip, partner, owner), np.where(flip, owner, partner)
        np_s = types(scalar).numpy
        names = ("touching", "normal_out", "overlap_out", "normal_force", "normal_elastic", "tangential_force",
                 "tangential_elastic", "sliding", "torque_i", "torque_j", "reverse_force")
        kinds = (wp.int32, vec3, scalar, scalar, scalar, vec3, vec3, wp.int32, vec3, vec3, vec3)
        out = {name: wp.zeros(P, dtype=dt, device=dev) for name, dt in zip(names, kinds)}
        kernel = make_pair_network_kernel(scalar, f.friction, f.damping, f.tangential)
        wp.launch(kernel, dim=P, device=dev, inputs=[
            m.particle_radius, m.particle_mass, m.particle_material, m.pair_constants, m.num_materials, v_ref, tol,
            st.positions, v_d, w_d,
            wp.array(first.astype(np.int32), dtype=wp.int32, device=dev),
            wp.array(second.astype(np.int32), dtype=wp.int32, device=dev),
            wp.array(flat.astype(np.int32), dtype=wp.int32, device=dev),
            wp.array(np.where(flip, -1.0, 1.0).astype(np_s), dtype=scalar, device=dev), c.contact_history],
            outputs=[out[name] for name in names])
        o = {name: arr.numpy() for name, arr in out.items()}
        o = {name: v if v.dtype.kind == "i" else v.astype(np.float64) for name, v in o.items()}
        t = o["touching"] == 1
        i, j = first[t], second[t]
        x = st.positions.numpy()[:a].astype(np.float64)
        r = m.radius_np
        n = o["normal_out"][t]
        overlap = o["overlap_out"][t]
        fn, fn_el = o["normal_force"][t], o["normal_elastic"][t]
        ft, ft_el = o["tangential_force"][t], o["tangential_elastic"][t]
        point = x[i] + (r[i] - 0.5 * overlap)[:, None] * n
        pairs = _sorted(ContactTable(
            "pair", slot_ids[i].astype(np.int64), slot_ids[j].astype(np.int64), x[i], point, n, x[j] - x[i], overlap,
            fn_el, fn - fn_el, ft_el, ft - ft_el, o["sliding"][t] == 1, o["torque_i"][t], o["torque_j"][t],
            o["reverse_force"][t]))

    wall_table = _empty("wall")
    kw = c.wall_contacts
    if walls and kw:
        count = np.minimum(c.record_count.numpy()[:a], kw)
        rows = np.flatnonzero(np.arange(kw)[None, :] < count[:, None])
        if len(rows):
            C = len(rows)
            slot = rows // kw
            x = st.positions.numpy()[slot].astype(np.float64)
            r = m.radius_np[slot]
            rec_n = c.record_normal.numpy()[rows].astype(np.float64)
            rec_overlap = c.record_overlap.numpy()[rows].astype(np.float64)
            rec_wall = c.record_wall.numpy()[rows]
            point = x - (r - rec_overlap)[:, None] * rec_n
            v_wall, w_wall = np.zeros((C, 3)), np.zeros((C, 3))
            if f.moving_walls:  # the wall's velocity at the contact point, as the wall stage takes it
                wl = sim.walls
                sv = wl.surface_velocity.numpy()[rec_wall].astype(np.float64)
                w_wall = wl.angular_velocity.numpy()[rec_wall].astype(np.float64)
                v_wall = (wl.velocity.numpy()[rec_wall] + np.cross(w_wall, point - wl.origin.numpy()[rec_wall])
                          + sv - np.sum(sv * rec_n, 1)[:, None] * rec_n)
            np_s = types(scalar).numpy
            out = {name: wp.zeros(C, dtype=dt, device=dev) for name, dt in (
                ("normal_force", scalar), ("normal_elastic", scalar), ("tangential_force", vec3),
                ("tangential_elastic", vec3), ("sliding", wp.int32), ("torque_sphere", vec3))}
            kernel = make_wall_network_kernel(scalar, f.friction, f.damping, f.tangential)
            history = c.wall_history if f.friction else wp.zeros(1, dtype=vec3, device=dev)
            wp.launch(kernel, dim=C, device=dev, inputs=[
                m.particle_radius, m.particle_mass, m.particle_material, m.wall_constants, m.num_walls, v_ref, tol,
                st.positions, v_d, w_d, wp.array(rows.astype(np.int32), dtype=wp.int32, device=dev),
                c.record_wall, c.record_key, c.record_normal, c.record_overlap, c.wall_key, history,
                wp.array(v_wall.astype(np_s), dtype=vec3, device=dev),
                wp.array(w_wall.astype(np_s), dtype=vec3, device=dev)],
                outputs=[out[name] for name in ("normal_force", "normal_elastic", "tangential_force",
                                               "tangential_elastic", "sliding", "torque_sphere")])
            o = {name: arr.numpy() for name, arr in out.items()}
            fn, fn_el = o["normal_force"].astype(np.float64), o["normal_elastic"].astype(np.float64)
            ft, ft_el = o["tangential_force"].astype(np.float64), o["tangential_elastic"].astype(np.float64)
            wall_id = np.empty(max(len(sim._wall_internal), 1), np.int64)
            wall_id[sim._wall_internal] = np.arange(len(sim._wall_internal))
            wall_table = _sorted(ContactTable(
                "wall", slot_ids[slot].astype(np.int64), wall_id[rec_wall], x, point, -rec_n, point - x, rec_overlap,
                fn_el, fn - fn_el, ft_el, ft - ft_el, o["sliding"] == 1, o["torque_sphere"].astype(np.float64),
                np.zeros((C, 3))))
    return ContactNetwork(float(sim.time), int(sim.steps), ids, pairs, wall_table)


def _sorted(t: ContactTable) -> ContactTable:
    order = np.lexsort((t.second, t.first))
    return ContactTable(t.kind, *(None if v is None else v[order] for v in
                                  (getattr(t, fld.name) for fld in dataclasses.fields(t)[1:])))
