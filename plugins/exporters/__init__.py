"""Stages of kind ``exporter``: the files a run writes.
"""
