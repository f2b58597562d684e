"""Shipped YAML configs; installed as the package data ``gridmpc_env.configs``."""
