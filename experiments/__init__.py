"""Experiments: the benchmarks and studies behind the numbers in the README and docs.

They live apart from the product (`opengraspgen` does not import them, and they are not installed
with it) and call only its public functions. Run one from the repository root, e.g.
`python -m experiments.label --help`; `make bench-*` runs each with the default DAG's folders and
writes its JSON under reports/bench/. Their options for the DAG's folders come from
`opengraspgen.cli.DAG_PATHS` (`@dag_paths()`), as the stages' do."""
