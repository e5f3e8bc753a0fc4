"""Stages of kind ``repair``: turn a real-world mesh into one the field can be solved on.
"""
