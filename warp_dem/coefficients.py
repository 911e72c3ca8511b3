"""A material's coefficients changed in a running simulation (``Simulation.set_material``): the new
scene and plan (host pair parameters, Rayleigh time, peak overlap) that follow from them, or a refusal
that names the value and why.

What can change is what the compiled kernels can take: friction, restitution, rolling friction and the
moduli, where the kernels have the physics for them and the run's dt stays stable. Density cannot (the
spheres' masses follow from it).
"""

from __future__ import annotations

import copy
import dataclasses

from . import validate as ck
from .inlets import with_inlet_spheres
from .materials import Material
from .model import check_precision, host_pair_parameters, scene_features
from .timestep import automatic_dt, expected_impact_speed, peak_overlap

#: a stiffer material is taken while the run's dt is at most STIFFER times the automatic dt of the new
#: one (0.4 t_R, t_H/10: still stable), the automatic dt (0.2 t_R, t_H/20) having that margin
STIFFER = 2.0
#: the fields of a Material that can change (density would change the spheres' masses)
FIELDS = ("youngs_modulus", "poisson_ratio", "restitution", "friction", "static_friction", "rolling_friction",
          "cohesion")


def material_index(who: str, material, materials: list, names: list) -> int:
    """The index of ``material`` (an index, a name of ``names`` or one of ``materials``) in ``materials``."""
    if isinstance(material, str):
        if material not in names:
            raise ValueError(f"{who}: material={material!r} is not a material of this simulation; allowed: "
                             f"{', '.join(map(repr, names))} (or an index 0 to {len(materials) - 1})")
        return names.index(material)
    if isinstance(material, Material):
        if material not in materials:
            raise ValueError(f"{who}: material={material!r} is not one of this simulation's materials; allowed: "
                             f"an index 0 to {len(materials) - 1}, a name ({', '.join(map(repr, names))}), or one of "
                             "sim.scene.materials")
        return materials.index(material)
    return ck.integer(f"{who}: material", material, 0, len(materials) - 1)


def _given(fields: dict) -> str:
    return ", ".join(f"{n}={v!r}" for n, v in fields.items())


def change(scene, plan, names: list, material, fields: dict):
    """The (scene, plan) of a run of ``scene`` under ``plan`` (an ``options.Plan``) once ``material`` (see
    ``material_index``; ``names``: the materials' names) takes ``fields`` (any of ``FIELDS``, checked as
    ``Material`` checks them), its walls of that material too; None where nothing changes. Refused with
    a ValueError: density, no fields, a change that needs kernels the plan's features lack, a modulus so
    stiff that the plan's dt exceeds ``STIFFER`` times the new automatic dt, a material made equal to
    another; a TypeError for an unknown field."""
    who = "set_material"
    k = material_index(who, material, scene.materials, names)
    if not fields:
        raise ValueError(f"{who}: give the fields to change; allowed: {', '.join(FIELDS)}")
    for name in fields:
        if name == "density":
            raise ValueError(f"{who}: density={fields[name]!r}: a material's density cannot change in a running "
                             f"simulation (the spheres' masses follow from it); allowed: {', '.join(FIELDS)}")
        if name not in FIELDS:
            raise TypeError(f"{who}: unknown field {name!r}; allowed: {', '.join(FIELDS)}")
    label = f"material {k} ({names[k]!r})"
    old = scene.materials[k]
    try:
        new = dataclasses.replace(old, **fields)
    except (TypeError, ValueError) as e:
        raise type(e)(f"{who}: {label}: {e}") from None
    if new == old:
        return None
    for j, other in enumerate(scene.materials):
        if j != k and other == new:
            raise ValueError(f"{who}: {label} would become equal to material {j} ({names[j]!r}); a scene keeps one "
                             "entry per distinct material: change one of them, or both")
    changed = copy.copy(scene)
    changed.materials = [new if j == k else m for j, m in enumerate(scene.materials)]
    changed.planes = [dataclasses.replace(p, material=new) if p.material == old else p for p in scene.planes]
    changed.meshes = [dataclasses.replace(w, material=new) if w.material == old else w for w in scene.meshes]
    o, f = plan.options, plan.features
    host = host_pair_parameters(changed, o.damping)
    design = with_inlet_spheres(changed)
    try:
        check_precision(design, o.precision, host)
    except ValueError as e:
        raise ValueError(f"{who}: {label}: {e}") from None
    now = scene_features(changed, host, o.precision, o.damping, o.rolling, o.specialize, f.wall_loads, o.tangential)
    for needs, compiled, what in ((now.friction, f.friction, "friction (tangential springs)"),
                                  (bool(now.rolling), bool(f.rolling), "rolling resistance")):
        if needs and not compiled:
            raise ValueError(f"{who}: {label}: {_given(fields)} needs {what}, which this simulation's kernels were "
                             "compiled without (every pair had none): a change that needs another compilation is "
                             "refused; start a new Simulation with it (or build this one with specialize=False, "
                             "which compiles every kind of contact)")
    if now.cohesion != f.cohesion and now.cohesion:
        raise ValueError(f"{who}: {label}: {_given(fields)} needs the cohesion model {now.cohesion!r}, which this "
                         f"simulation's kernels were compiled without (they have {f.cohesion or 'none'!r}): start a new "
                         "Simulation with it")
    rayleigh, peak = plan.rayleigh_time, plan.peak_overlap
    if design.num_spheres:  # (none: every sphere has left and none comes, no contact to resolve)
        before, _ = automatic_dt(plan.host_pairs, with_inlet_spheres(scene))
        after, rayleigh = automatic_dt(host, design)
        if plan.dt > STIFFER * after and after < before:
            raise ValueError(f"{who}: {label}: {_given(fields)} gives an automatic dt of {after:.4g} s (it was "
                             f"{before:.4g} s), less than 1/{STIFFER:g} of this run's dt={plan.dt:.4g} s: the steps "
                             "would be too long for the stiffer contacts; allowed: values whose automatic dt stays "
                             f"at least dt/{STIFFER:g} (a new run with them picks its own dt)")
        speed = expected_impact_speed(design)
        peak = (peak_overlap(host, design, speed), speed)
    return changed, dataclasses.replace(plan, pairs=host.pairs, wall_pairs=host.wall_pairs, rayleigh_time=rayleigh,
                                        peak_overlap=peak)
