"""Stages of kind ``embedder``: the filtered graph placed in space as joints.
"""
