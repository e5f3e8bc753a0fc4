"""Stages of kind ``field``: the scalar functions whose contour graph becomes the skeleton.
"""
