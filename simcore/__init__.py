"""simcore: a batched phasor (RMS) simulator for grids with GSC grid-forming converters.

Every dynamic array carries a leading realisation axis ``(B, ...)``; ``B = 1`` is an ordinary run.
"""
