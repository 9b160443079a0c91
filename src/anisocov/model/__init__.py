"""The paper's model and its extensions, as pure math: arrays in, arrays out, no state.

geometry (angles, array types), dynamics (the unicycle (1)), sensing (S_i of Eq. (3) over the
sector) and sensing_disc (the isotropic baseline's disc), coverage (Q, the errors (5)-(6), the
footprint integrals (18)), avoidance (A_ij of Eqs. (7)-(14) and every gradient), control (the
local law (19), the avoidance law (22)/(32), switching), supervisor (Sec. V waypoints),
occlusion (what blocks a camera), shapes (polygonal domains and obstacles), neighbours (pair
search) and safety (the discrete-time guard).

Layer: above `kernels`. It may import `kernels` (a reference may hand its loop to its
compiled twin) and `_version`, nothing else of anisocov: no scenario, no loop, no files.
"""
