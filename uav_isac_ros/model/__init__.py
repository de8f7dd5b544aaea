"""The system model of the seed: what every method, the judge and the certificate share.

``system`` (``Model``: the SI constants of a scenario, g0, eta, the radar constant, d0_bar, the slot
length; exact rate, throughput and echo SNR, ``eq:op_obj``), ``crb`` (Fisher information and CRB of a
window of echo slots, ``eq:crb_a`` to ``eq:crb``, vectorized over start slots and targets; gradient),
``omega`` (the deployment region Omega of Lemma 1 as discs), ``regions`` (circles, simple polygons and
their union D: validation, membership, sampling, projection, the canonical form), ``schedule`` (the
exact LP for the shares of a fixed trajectory), ``loop`` and ``shapes`` (a periodic trajectory in
time; circles and star polygons), ``localization`` (the range measurement model), ``units`` and
``scaling`` (dB conversions; the length unit of the scaled problems). Plain numpy and scipy: nothing
here imports a method, the planner or ROS.
"""
