"""Stages of kind ``template``: anatomy templates that name and place the joints.
"""
