"""The judge: whether a trajectory meets the constraints of (OP), by exact formulas.

``exact`` (``exact_check``: the speed limit, detection over D and the CRB of every start slot, the
CRB judged by the proof of ``certificate.certify``, never by a sample; ``CheckReport``) and ``audit``
(``RegionAudit``: the whole-region worst-point search that gives the check its local maxima, which
the methods and the reference set F receive as candidates; the search is never the judge). Every
trajectory that leaves the core has passed ``exact_check``, whichever method produced it; nothing
here imports a method or the planner.
"""
