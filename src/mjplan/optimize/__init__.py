"""The segment optimizer: chapter 3 of the thesis (Algorithms 3.1-3.4).

``operators`` (Gauss-Legendre nodes, L^-1, D), ``mesh`` (elements, convergence test and
re-meshing), ``manifold`` (choice of z, closure of q_m, initial guess), ``problem`` (the
transcribed window: cost, gradient, constraints), ``solver`` (SQP / sequential SOCP on
Clarabel) and ``window`` (Algorithm 3.1 for one window).
"""
