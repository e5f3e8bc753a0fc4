"""Stages of kind ``skinning``: the skin weights that bind the input mesh to the final skeleton.
"""
