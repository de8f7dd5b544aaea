"""The SCP family (``scp``, ``paper``, ``taylor-adaptive``, ``taylor-fixed``): the seed's successive
convex approximation of (OP) on its convex surrogates, solved with CVXPY and Clarabel.

``surrogates`` (the bounds of Section IV with the errata, one formula for numpy and CVXPY,
normalised), ``subproblem`` ((P2), (P4) and the projection; Clarabel retries; with a tracking
tolerance every CRB row plans against a robust factor), ``rows`` (which CRB windows enter),
``initialization`` (Algorithm 1 a), ``feasibility`` (its steps b to e), ``reference_targets`` (the
seed's randomized reference set F), ``method`` (``scp``, the project's lazy-window SCP, and
``paper``, Algorithm 1 as published) and ``taylor`` (the Section V benchmarks). Every candidate is
judged by ``check.exact_check``; the registry imports this package only when one of these methods
runs, so ``default`` never loads CVXPY.
"""
