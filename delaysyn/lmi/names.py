"""The names of the conditions, as the builders and their readers spell them."""

from __future__ import annotations

#: Theorem 1: P > 0 (33), the R-conditions (34), the main LMI (35) (< 0).
LMI_33 = "(33)"
LMI_35 = "(35)"
#: Algorithm 1: the convex step (71) (< 0).
LMI_71 = "(71)"
