"""dexplore: dexterous manipulation from human hand-object MoCap with
reference-scoped exploration (Dexplore, CoRL 2025), on NVIDIA Warp and Newton."""

__version__ = "0.1.0"
