"""The committed RL baselines (``*.zip`` with ``*.json`` manifests), installed as ``agents.models``.

A regular package (not a namespace one), so that ``importlib.resources`` gives a real folder.
"""
