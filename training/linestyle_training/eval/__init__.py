"""Evaluation of a trained model (supplementary §4-§5, Table 1): embedding error, disentanglement,
interpolation metrics, temporal coherence, generalisation and the vanilla StyleGAN2 baseline.

``metrics`` holds the measurements as plain functions, ``embedding`` the torch L-BFGS keyframe
embedding with the blur pyramid (supp. eq. 1), ``heldout`` the held-out drawings (NPR with unseen
parameters, edited NPR, freehand-like jittered NPR), ``figures`` PIL-only plots and ``report`` the
whole evaluation behind ``linestyle-train eval``.
"""
