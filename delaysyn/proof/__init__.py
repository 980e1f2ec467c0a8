"""The independent checker: Theorem 1's conditions rebuilt from a certificate file in ball arithmetic.

Nothing here imports the solver path (``delaysyn.lmi``, ``delaysyn.decomposition``,
``delaysyn.certificate``, the interior-point method, ``delaysyn.analysis``, the solvers,
``delaysyn.normalise``, ``delaysyn.programs``): the problem loader, the model's dataclasses, the
expression language, numpy and python-flint's ``arb`` balls are all it uses.
"""
