"""Grasp synthesis, validation, the grasp store, interpolated demonstrations and demo-seeded replay."""

from crossgrasp.demos.sdf import ObjectSDF
from crossgrasp.demos.synthesis import Candidates, GraspSynthesizer, SynthConfig

__all__ = ["Candidates", "GraspSynthesizer", "ObjectSDF", "SynthConfig"]
