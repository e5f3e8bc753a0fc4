"""Stages of kind ``head``: the head vertex and the file's up axis, found from the shape.
"""
