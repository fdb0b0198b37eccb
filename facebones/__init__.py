"""facebones: automatic face rigs from a static head mesh.

Pipeline (one module per stage): ``frame`` → ``grouping`` → ``placement`` → ``skeleton`` →
``weights`` → ``export``; ``io`` and ``cli`` sit at the edges.
"""

__version__ = "0.1.0"
