"""Tools beside the pipeline: pictures (``render``), comparisons of configurations
(``compare``) and scores against an artist's skeleton (``evaluation``). The pipeline never
imports them; the CLI, the preview exporter and the benchmarks do.
"""
