"""The energy terms of the implicit step, one class each (:class:`~softhand.sim.terms.base.EnergyTerm`),
and the list the solver iterates."""

from __future__ import annotations

import warp as wp

from softhand.sim.arrays import ObjectSamples
from softhand.sim.terms.base import EnergyTerm, TermContext
from softhand.sim.terms.elastic import ElasticTets
from softhand.sim.terms.floor import FloorContact
from softhand.sim.terms.joint_axes import JointAxisTerms
from softhand.sim.terms.object_pairs import ObjectPairContact
from softhand.sim.terms.sample_contact import SampleContact
from softhand.sim.terms.skin_contact import SkinObjectContact
from softhand.sim.terms.springs import Springs

__all__ = [
    "ElasticTets", "EnergyTerm", "FloorContact", "JointAxisTerms", "ObjectPairContact", "SampleContact",
    "SkinObjectContact", "Springs", "TermContext", "build_terms",
]  # fmt: skip


def object_samples(ctx: TermContext) -> ObjectSamples:
    """The objects' surface samples on the device: shared by the floor, skin and object-pair terms."""
    m, d = ctx.model, ctx.device
    return ObjectSamples(
        wp.array(m.sample_body, dtype=int, device=d),
        ctx.vec3(m.sample_local),
        wp.array(m.sample_stiffness, dtype=wp.float64, device=d),
        wp.array(m.sample_friction, dtype=wp.float64, device=d),
    )


def build_terms(ctx: TermContext) -> list[EnergyTerm]:
    """The terms of ``ctx.model``'s step, in the order their sums accumulate (part of the result): the
    hand's (tets, springs, joint axes), the floor, then the contacts that exist only with objects."""
    samples = object_samples(ctx)
    terms: list[EnergyTerm] = [ElasticTets(ctx), Springs(ctx), JointAxisTerms(ctx), FloorContact(ctx, samples)]
    if len(ctx.model.object_shape_kind):
        skin = SkinObjectContact(ctx)
        terms += [SampleContact(ctx, samples, skin), skin]
        if len(ctx.model.pair_sample):
            terms.append(ObjectPairContact(ctx, samples, skin))
    return terms
