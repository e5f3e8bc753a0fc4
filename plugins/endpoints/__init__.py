"""Stages of kind ``endpoints``: the head's Dirichlet value and the extremities.
"""
