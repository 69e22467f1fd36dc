"""dexplore_kernels: pure Warp kernels for Dexplore (surface vectors, contacts, rewards,
terminations, reference scopes, observations). No torch, no newton import."""
