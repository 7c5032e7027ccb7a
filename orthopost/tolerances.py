"""Tolerances and default resolutions, in one place, each with its reason.

Lengths in mm, times in s.
"""

#: Default largest path-length step between samples (mm).  0.5 mm resolves the
#: Orthoglide's conditioning variation (psi changes by < 0.5 % per 0.5 mm inside
#: the prescribed cube) while keeping a 1 M-line program near 10 M samples.
MAX_STEP = 0.5

#: Default arc chord tolerance (mm): 1 µm, below the machine's repeatability.
ARC_CHORD = 1e-3

#: Segments shorter than this (mm) are treated as zero-length: no samples.
#: 1e-9 mm is far below the 1e-4 resolution of any G-code word.
ZERO_LENGTH = 1e-9

#: Direct kinematics must return inverse kinematics' input within this (mm).
DK_ROUND_TRIP = 1e-9

#: Relative tolerance when comparing a measured value with a limit, so that a
#: value that equals its limit up to rounding (e.g. a stroke end reached
#: exactly) is not reported: 1e-9 relative.
LIMIT_RTOL = 1e-9

#: Planned-trajectory verification: finite-difference actuator rates may
#: exceed their limits by at most this fraction (0.5 %, issue 4).
PLAN_VERIFY_RTOL = 5e-3

#: Junction deflection (rad) below which two segments count as tangent: G61
#: does not stop there.  1e-4 rad covers the tangent mismatch of arc end points
#: rounded to 1e-4 mm on segments longer than ~1 mm (CAM output), and is far
#: below any corner a programmer means (0.0057 degrees).
CORNER_ANGLE = 1e-4

#: Fraction of each actuator's acceleration limit that the direction change at
#: a blended corner may take (the rest stays for the path acceleration and the
#: centripetal term of the neighbouring steps); docs/time-law.md, junction model.
CORNER_SHARE = 0.5
