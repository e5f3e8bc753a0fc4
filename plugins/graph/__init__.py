"""Stages of kind ``graph``: the contour (Reeb) graph of the field, filtered.
"""
