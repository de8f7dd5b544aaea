"""The NLP method (``default``): (OP) on the exact model, IPOPT with exact derivatives (CasADi),
semi-infinite exchange with tracked CRB maxima, several starts.

Modules: ``problem`` (the CasADi graph and its compiled solver), ``instance`` (one scenario's
parameters, bounds and rows), ``maxima`` (each window's local CRB maxima and where on D they
sit), ``maxima_motion`` (how a maximum moves with the trajectory), ``exchange`` (the rounds from one
start), ``starts`` (initial loops), ``method`` (the method).
"""
from uav_isac_ros.methods.nlp.method import plan_nlp

__all__ = ["plan_nlp"]
