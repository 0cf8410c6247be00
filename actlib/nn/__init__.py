"""Flax (linen) building blocks shared by the methods: encoders, decoders, per-factor energies,
policy heads, the bijective adapters of Nash-ACF and the segment summary of NMS-ACF."""

from actlib.nn.adapters import CouplingAdapter, starting_at
from actlib.nn.decoders import CNNDecoder, MLPDecoder, make_decoder
from actlib.nn.encoders import ENCODER_KINDS, CNNEncoder, MLPEncoder, make_encoder
from actlib.nn.energy import FactorEnergies, StackedMLP
from actlib.nn.heads import PolicyHead
from actlib.nn.summary import SegmentSummary, masked_attention

__all__ = ["CouplingAdapter", "starting_at", "ENCODER_KINDS", "CNNEncoder", "MLPEncoder", "make_encoder", "CNNDecoder", "MLPDecoder", "make_decoder", "FactorEnergies", "StackedMLP", "PolicyHead",
           "SegmentSummary", "masked_attention"]
