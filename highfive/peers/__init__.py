"""Reference peers: other planners run on our problems with our exact checker.

:mod:`highfive.peers.ompl` adapts OMPL's RRTstar (an optional dependency: the ``peer``
extra); importing this package does not import OMPL.
"""
