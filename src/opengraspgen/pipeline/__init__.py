"""The DAG's wiring: the registry of params.yaml sections, `--set` overrides, and the smoke run of
the whole DAG in a throw-away workspace."""
